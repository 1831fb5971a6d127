#!/usr/bin/env python3
"""Writes the OBJ of issue 10's disk case: two coaxial 256-sided disks of radius 0.8, one unit
apart, facing each other (each one n-gon face, which readers split into fan triangles).
Usage: python3 bench/remesh/two_disks.py > crates/radiosity/tests/data/remesh/two_disks.obj"""
import math

N, R, H = 256, 0.8, 1.0
print("# Two coaxial 256-gon disks, radius 0.8, 1 apart, facing each other (bench/remesh/two_disks.py)")

for z in (0.0, H):
    for k in range(N):
        a = 2 * math.pi * k / N
        print(f"v {R * math.cos(a):.12f} {R * math.sin(a):.12f} {z}")
print("o bottom")
print("f " + " ".join(str(k + 1) for k in range(N)))
print("o top")
print("f " + " ".join(str(N + k + 1) for k in reversed(range(N))))
