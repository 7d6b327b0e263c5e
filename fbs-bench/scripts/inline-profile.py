#!/usr/bin/env python3
"""Attribute `perf record` samples of the hot functions to the inlined functions they ran in.

fbs-cpu's packet and cell code is inlined into a few large functions (`search_avx512`,
`monotone_avx512`, `TileCtx::cell`, ...), so `perf report` gives one line per function and
`perf annotate` attributes lines to the innermost inlined frame (a SIMD intrinsic). This reads
the leaf address of every sample (`perf script`), resolves its inline chain with `addr2line -i`
and counts the samples per (function, first frame in the named source file past line MIN_LINE).

  usage: inline-profile.py PERF_DATA BINARY SYMBOL_REGEX [SOURCE_FILE [MIN_LINE [DEPTH]]]
  e.g.:  CARGO_PROFILE_RELEASE_DEBUG=line-tables-only CARGO_TARGET_DIR=target/lines \\
             cargo build --release -p fbs-cli
         perf record -e cpu-clock -F 5000 -g -o p.data target/lines/release/fbs render \\
             paper-16384 --size 1024x1024 --repeat 20 -o x.png
         inline-profile.py p.data target/lines/release/fbs 'packet::(search|monotone)_avx512$' \\
             packet.rs 573 2
(packet.rs lines up to 573 are the `Wide` impls: skipped, so a sample lands in the step that
called the vector operation.)
"""
import collections
import re
import subprocess
import sys


def load_bias(binary):
    """vaddr - file offset of the executable segment (perf script prints file-relative ips)."""
    out = subprocess.run(["readelf", "-lW", binary], capture_output=True, text=True).stdout
    for line in out.splitlines():
        f = line.split()
        if f and f[0] == "LOAD" and "E" in f[-2:-1][0]:
            return int(f[2], 16) - int(f[1], 16)
    return 0


def main():
    data, binary, pattern = sys.argv[1:4]
    source = sys.argv[4] if len(sys.argv) > 4 else None
    min_line = int(sys.argv[5]) if len(sys.argv) > 5 else 0
    depth = int(sys.argv[6]) if len(sys.argv) > 6 else 1
    sym_re = re.compile(pattern)
    script = subprocess.run(["perf", "script", "-i", data, "-F", "ip,sym"],
                            capture_output=True, text=True).stdout
    leaves = collections.Counter()
    total = 0
    for record in script.split("\n\n"):
        lines = [l for l in record.strip().splitlines() if l.strip()]
        if not lines:
            continue
        total += 1
        f = lines[0].split(None, 1)
        if len(f) == 2 and sym_re.search(f[1]):
            leaves[(f[1].strip(), int(f[0], 16))] += 1
    if not leaves:
        sys.exit("no samples in functions matching " + pattern)
    bias = load_bias(binary)
    keys = list(leaves)
    addrs = [hex(ip + bias) for _, ip in keys]
    out = subprocess.run(["addr2line", "-f", "-i", "-C", "-a", "-e", binary] + addrs,
                         capture_output=True, text=True).stdout.splitlines()
    chains, cur, i = {}, None, 0
    while i < len(out):
        if out[i].startswith("0x"):
            cur = int(out[i], 16)
            chains[cur] = []
            i += 1
        else:
            chains[cur].append((out[i], out[i + 1] if i + 1 < len(out) else ""))
            i += 2
    agg, per_fn = collections.Counter(), collections.Counter()
    for (sym, ip), n in leaves.items():
        frames = []
        for fn, loc in chains.get(ip + bias, []):
            m = re.search(r"([^/]+):(\d+)", loc)
            if not m or (source and m.group(1) != source) or int(m.group(2)) <= min_line:
                continue
            frames.append(re.sub(r"<.*", "", fn).split("::")[-1])
        top = sym.split("::")[-1]
        agg[(top, " < ".join(frames[:depth]) or "?")] += n
        per_fn[top] += n
    print(f"{total} samples; in the functions matched: "
          + ", ".join(f"{k} {v}" for k, v in per_fn.most_common()))
    for (top, chain), n in agg.most_common(40):
        print(f"{n:7d} {100 * n / total:5.1f}%  {top} > {chain}")


if __name__ == "__main__":
    main()
