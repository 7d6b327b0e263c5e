"""The ratios paper-1024 / paper-0 (target <= 3) and paper-16384 / paper-0 (target <= 6) from
frames.csv (rounds.sh): per round (each round's `fbs render` medians), pooled over every frame,
and fastest frames; and per round over the warm frames only (frame index >= WARM = 4: in a fresh
process the first four frames of a 1024x1024 render page-fault their output buffers in)."""
import csv, statistics as st, sys
rows = list(csv.DictReader(open(sys.argv[1])))
scenes = ["paper-0", "paper-1024", "paper-16384"]
med = {s: {} for s in scenes}
frames = {s: [] for s in scenes}
WARM = 4
warm = {s: {} for s in scenes}
for r in rows:
    med[r["scene"]][int(r["round"])] = float(r["median_ms"])
    frames[r["scene"]].append(float(r["frame_ms"]))
    if int(r["frame"]) >= WARM:
        warm[r["scene"]].setdefault(int(r["round"]), []).append(float(r["frame_ms"]))
rounds = sorted(med["paper-0"])
print(f"{len(rounds)} rounds")
for s in scenes:
    m = [med[s][i] for i in rounds]
    print(f"{s}: per-round medians min {min(m):.2f} median {st.median(m):.2f} max {max(m):.2f} ms; "
          f"fastest frame {min(frames[s]):.2f} ms")
for s, target in [("paper-1024", 3), ("paper-16384", 6)]:
    per = [med[s][i] / med["paper-0"][i] for i in rounds]
    below = sum(x <= target for x in per)
    print(f"{s} / paper-0 (target <= {target}): median of per-round ratios {st.median(per):.2f} "
          f"(quartiles {st.quantiles(per, n=4)[0]:.2f}-{st.quantiles(per, n=4)[2]:.2f}; "
          f"{below} of {len(per)} rounds at or below); pooled medians "
          f"{st.median(frames[s]) / st.median(frames['paper-0']):.2f}; fastest frames "
          f"{min(frames[s]) / min(frames['paper-0']):.2f}")
if all(warm[s] for s in scenes):
    for s, target in [("paper-1024", 3), ("paper-16384", 6)]:
        per = [st.median(warm[s][i]) / st.median(warm["paper-0"][i]) for i in rounds]
        below = sum(x <= target for x in per)
        print(f"{s} / paper-0 over the warm frames (index >= {WARM}): median of per-round ratios "
              f"{st.median(per):.2f} ({below} of {len(per)} rounds at or below {target}); "
              f"warm medians paper-0 {st.median(st.median(warm['paper-0'][i]) for i in rounds):.2f} ms, "
              f"{s} {st.median(st.median(warm[s][i]) for i in rounds):.2f} ms")
