#!/usr/bin/env python3
"""Writes the scene files of fbs-bench/scenes/: a radius-0.8 ball with N overlapping bumps and
dents (the perturbations of the built-in `bumps-N`, drawn by the same SplitMix64 generator), for
N = 0, 16, 64, 256, in five forms:

- `ball-N.toml`: the one object under the default (orthographic) camera: `bumps-N` as a file;
- `ball-persp-N.toml`: the same object under a perspective camera on the +z axis whose field of
  view gives the ball about the orthographic frame's coverage (half of the image);
- `ball-csg-N.toml`: three objects, `ball - hole | slab`: the perturbed ball minus a tilted
  cylinder, union a flat ellipsoid (a brim around the ball);
- `ellipsoid-bumps-N.toml`: the ball with each bump and dent an ellipsoid (radii 1.4 r, r,
  0.7 r, turned by a random rotation) instead of a sphere of radius r, the same heights;
- `mixed-bumps-N.toml`: half of the bumps and half of the dents those ellipsoids, the others
  the spheres of `ball-N` (perturbations i with i // 2 odd are ellipsoids), interleaved.

Run from anywhere: `python3 fbs-bench/scripts/target-scenes.py`; the files are rewritten in place.
"""
import math
import os

MASK = (1 << 64) - 1
COUNTS = [0, 16, 64, 256]
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenes")


class SplitMix64:
    """fbs_core::builtin::SplitMix64."""

    def __init__(self, seed):
        self.s = seed

    def next_u64(self):
        self.s = (self.s + 0x9E3779B97F4A7C15) & MASK
        z = self.s
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        return z ^ (z >> 31)

    def unit(self):
        return (self.next_u64() >> 11) / float(1 << 53)

    def range(self, a, b):
        return a + (b - a) * self.unit()

    def direction(self):
        z = self.range(-1.0, 1.0)
        phi = self.range(0.0, 2.0 * math.pi)
        r = math.sqrt(max(1.0 - z * z, 0.0))
        return [r * math.cos(phi), r * math.sin(phi), z]


def bumps(n):
    """The perturbations of `bumps-N`: (centre, radius, form factor)."""
    g = SplitMix64(0x00F05EED00000002)
    out = []
    for i in range(n):
        u = g.direction()
        dist = 0.8 + g.range(-0.05, 0.05)
        r = g.range(0.15, 0.30)
        a = g.range(0.05, 0.20)
        r2 = r * r
        r6 = r2 * r2 * r2
        f = (a if i % 2 == 0 else -a) / r6
        out.append(([c * dist for c in u], r, f))
    return out


def num(x):
    return repr(float(x))


def vec(v):
    return "[" + ", ".join(num(x) for x in v) + "]"


def rotation(g):
    """A random rotation matrix (a uniform unit quaternion, Shoemake's method)."""
    u1, u2, u3 = g.unit(), g.unit(), g.unit()
    a, b = math.sqrt(1.0 - u1), math.sqrt(u1)
    w, x, y, z = (a * math.sin(2 * math.pi * u2), a * math.cos(2 * math.pi * u2),
                  b * math.sin(2 * math.pi * u3), b * math.cos(2 * math.pi * u3))
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def ellipsoid_coefficients(m, radii, rot):
    """s (1 - (X - m)^T M (X - m)), M = R diag(1 / r_i^2) R^T, s = (r_x r_y r_z)^(2/3) (the
    ellipsoid shorthand's scale), as the ten coefficients of the scene format."""
    s = (radii[0] * radii[1] * radii[2]) ** (2.0 / 3.0)
    M = [[sum(rot[i][k] * rot[j][k] / radii[k] ** 2 for k in range(3)) for j in range(3)]
         for i in range(3)]
    Mm = [sum(M[i][j] * m[j] for j in range(3)) for i in range(3)]
    mMm = sum(m[i] * Mm[i] for i in range(3))
    return {
        "xx": -s * M[0][0], "yy": -s * M[1][1], "zz": -s * M[2][2],
        "xy": -2 * s * M[0][1], "xz": -2 * s * M[0][2], "yz": -2 * s * M[1][2],
        "x": 2 * s * Mm[0], "y": 2 * s * Mm[1], "z": 2 * s * Mm[2], "c": s * (1.0 - mMm),
    }


BALL = """[[object]]
name = "ball"
color = [0.45, 0.6, 0.85]
base = { sphere = { center = [0, 0, 0], radius = 0.8 } }
"""


def spheres(n):
    out = []
    for c, r, f in bumps(n):
        out.append("[[object.perturbation]]\n"
                   f"quadric = {{ sphere = {{ center = {vec(c)}, radius = {num(r)} }} }}\n"
                   f"form_factor = {num(f)}\n")
    return "\n".join(out)


def ellipsoids(n, which=lambda i: True):
    """The perturbations of `bumps-N`, those of the indices `which` takes as ellipsoids, the
    others as spheres (each ellipsoid's rotation drawn for its index either way, so an
    ellipsoid is the same in every file)."""
    g = SplitMix64(0x00F05EED00000003)
    out = []
    for i, (c, r, f) in enumerate(bumps(n)):
        rot = rotation(g)
        if not which(i):
            out.append("[[object.perturbation]]\n"
                       f"quadric = {{ sphere = {{ center = {vec(c)}, radius = {num(r)} }} }}\n"
                       f"form_factor = {num(f)}\n")
            continue
        radii = [1.4 * r, r, 0.7 * r]
        q = ellipsoid_coefficients(c, radii, rot)
        # The same height as the sphere's bump: f s^3 = f (r_x r_y r_z)^2 at the centre.
        fe = f * r ** 6 / (radii[0] * radii[1] * radii[2]) ** 2
        coefs = ", ".join(f"{k} = {num(v)}" for k, v in q.items())
        out.append("[[object.perturbation]]\n"
                   f"quadric = {{ coefficients = {{ {coefs} }} }}\n"
                   f"form_factor = {num(fe)}\n")
    return "\n".join(out)


def mixed(i):
    """Half of the bumps and half of the dents (they alternate in `bumps-N`): the pairs of
    odd index."""
    return (i // 2) % 2 == 1


def header(what, n):
    return (f"# {what}\n# Written by fbs-bench/scripts/target-scenes.py (N = {n}); "
            "do not edit by hand.\n\n")


PERSPECTIVE = """[camera]
projection = "perspective"
eye = [0, 0, 3]
target = [0, 0, 0]
fov_y = 38.1                         # the ball covers about half of the image, as in ball-N

"""

CSG_OBJECTS = """
[[object]]
name = "hole"
color = [0.9, 0.3, 0.2]
base = { cylinder = { center = [0, 0, 0], axis = [0.3, 0.2, 1.0], radius = 0.3 } }

[[object]]
name = "slab"
color = [0.75, 0.75, 0.8]
base = { ellipsoid = { center = [0, 0, 0], radii = [0.95, 0.12, 0.95] } }

[scene]
combine = "ball - hole | slab"
"""


def write(name, text):
    with open(os.path.join(OUT, name), "w") as f:
        f.write(text)


def main():
    os.makedirs(OUT, exist_ok=True)
    for n in COUNTS:
        body = BALL + ("\n" + spheres(n) if n else "")
        write(f"ball-{n}.toml", header(
            f"bumps-{n} as a file: a radius-0.8 ball with {n} overlapping bumps and dents.", n)
            + body)
        write(f"ball-persp-{n}.toml", header(
            f"ball-{n} under a perspective camera at about the same coverage.", n)
            + PERSPECTIVE + body)
        write(f"ball-csg-{n}.toml", header(
            f"ball-{n} minus a cylinder, union a flat ellipsoid.", n) + body + CSG_OBJECTS)
        ell = BALL + ("\n" + ellipsoids(n) if n else "")
        write(f"ellipsoid-bumps-{n}.toml", header(
            f"bumps-{n} with ellipsoidal bumps and dents (radii 1.4 r, r, 0.7 r, randomly "
            "turned).", n) + ell)
        mix = BALL + ("\n" + ellipsoids(n, mixed) if n else "")
        write(f"mixed-bumps-{n}.toml", header(
            f"bumps-{n} with half of the bumps and half of the dents ellipsoids as in "
            f"ellipsoid-bumps-{n}, the others spheres as in ball-{n}.", n) + mix)


if __name__ == "__main__":
    main()
