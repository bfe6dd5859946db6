"""Reads a PLY file with `plyfile` (an implementation nobody here wrote) and prints its vertex
properties, then one line per vertex: `x y z level value nx ny nz` (repr of the float32 values).

Usage: read_ply.py FILE.ply
"""

import sys

from plyfile import PlyData


def main():
    ply = PlyData.read(sys.argv[1])
    vertex = ply["vertex"]
    print("properties", " ".join(p.name for p in vertex.properties))
    for v in vertex.data:
        print(*(repr(float(v[name])) for name in ("x", "y", "z", "level", "value", "nx", "ny", "nz")))


if __name__ == "__main__":
    main()
