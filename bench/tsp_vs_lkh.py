#!/usr/bin/env python3
"""Benchmark p2x's open-path TSP solver against LKH-3 (PyPI `elkai`, runs=1).

Reference only: LKH is licensed for non-commercial use, so elkai is never a
dependency of p2x; install it yourself (`pip install elkai`) to run this.

Instances (seeded): random Euclidean points, random asymmetric costs, and
room-graph instances (metric closure of a random planar room grid with
doors), 10-200 nodes. Every instance is an open path from node 1, written as
an ATSP whose edges back into node 1 cost 0, solved by `p2x tsp --open-from 1`
and by elkai on the same integer matrix.

usage: python3 bench/tsp_vs_lkh.py [--p2x target/release/p2x] [--p2x-args "--kicks-per-node 20"] [--sizes 10,20,50,100,200] [--reps 3] [--first-rep 0] [--kinds euclid,asym,rooms]
"""
import argparse, math, os, random, subprocess, tempfile, time


def euclid(n, rng):
    pts = [(rng.uniform(0, 1000), rng.uniform(0, 1000)) for _ in range(n)]
    return [[round(math.dist(p, q)) for q in pts] for p in pts]


def asym(n, rng):
    base = euclid(n, rng)
    return [[0 if i == j else base[i][j] + rng.randint(0, 300) for j in range(n)] for i in range(n)]


def room_graph(n, rng):
    """Rooms on a jittered grid, doors to some grid neighbours (connected),
    costs = shortest paths over the doors (the room-order instances)."""
    side = math.ceil(math.sqrt(n))
    pos = [((i % side) * 60 + rng.uniform(-15, 15), (i // side) * 60 + rng.uniform(-15, 15)) for i in range(n)]
    inf = float("inf")
    d = [[0 if i == j else inf for j in range(n)] for i in range(n)]
    for i in range(n):
        for j in (i + 1, i + side):
            if j < n and (j != i + 1 or (i + 1) % side) and (rng.random() < 0.6 or j == i + side or i < side):
                w = round(math.dist(pos[i], pos[j]))
                d[i][j] = d[j][i] = w
    for k in range(n):
        dk = d[k]
        for i in range(n):
            dik = d[i][k]
            if dik == inf:
                continue
            di = d[i]
            for j in range(n):
                if dik + dk[j] < di[j]:
                    di[j] = dik + dk[j]
    return [[int(x) if x != inf else 10**6 for x in row] for row in d]


def open_matrix(m):
    return [[0 if j == 0 else m[i][j] for j in range(len(m))] for i in range(len(m))]


def path_cost(m, order):
    return sum(m[a][b] for a, b in zip(order, order[1:]))


def run_p2x(p2x, m, extra=()):
    n = len(m)
    with tempfile.NamedTemporaryFile("w", suffix=".atsp", delete=False) as f:
        f.write(f"NAME: bench\nTYPE: ATSP\nDIMENSION: {n}\nEDGE_WEIGHT_TYPE: EXPLICIT\nEDGE_WEIGHT_FORMAT: FULL_MATRIX\nEDGE_WEIGHT_SECTION\n")
        for row in m:
            f.write(" ".join(map(str, row)) + "\n")
        f.write("EOF\n")
        path = f.name
    out = subprocess.run([p2x, "tsp", path, "--open-from", "1", *extra], capture_output=True, text=True, check=True).stdout
    os.unlink(path)
    # "...: open path length L in T ms"
    words = out.split()
    return float(words[words.index("length") + 1]), float(words[words.index("in") + 1])


def run_lkh(m):
    import elkai

    t0 = time.perf_counter()
    tour = elkai.DistanceMatrix(open_matrix(m)).solve_tsp(runs=1)
    ms = (time.perf_counter() - t0) * 1e3
    tour = tour[:-1] if len(tour) > len(m) else tour
    k = tour.index(0)
    order = tour[k:] + tour[:k]
    return path_cost(m, order), ms


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--p2x", default="target/release/p2x")
    ap.add_argument("--sizes", default="10,20,50,100,200")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--first-rep", type=int, default=0, help="instances first-rep..first-rep+reps-1 of each size (other seeds)")
    ap.add_argument("--kinds", default="euclid,asym,rooms")
    ap.add_argument("--p2x-args", default="", help="extra arguments of `p2x tsp`, e.g. \"--kicks-per-node 20\"")
    args = ap.parse_args()
    kinds = args.kinds.split(",")
    print(f"{'kind':<10} {'n':>4} {'p2x len':>10} {'lkh len':>10} {'gap %':>7} {'p2x ms':>9} {'lkh ms':>9}")
    for kind, gen in (("euclid", euclid), ("asym", asym), ("rooms", room_graph)):
        if kind not in kinds:
            continue
        for n in map(int, args.sizes.split(",")):
            rows = []
            for rep in range(args.first_rep, args.first_rep + args.reps):
                rng = random.Random(1000 * n + rep)
                m = gen(n, rng)
                ours, ours_ms = run_p2x(args.p2x, m, args.p2x_args.split())
                lkh, lkh_ms = run_lkh(m)
                rows.append((ours, lkh, ours_ms, lkh_ms))
            ours = sum(r[0] for r in rows) / len(rows)
            lkh = sum(r[1] for r in rows) / len(rows)
            gap = 100 * sum((r[0] - r[1]) / r[1] for r in rows if r[1] > 0) / len(rows)
            print(f"{kind:<10} {n:>4} {ours:>10.1f} {lkh:>10.1f} {gap:>7.2f} {sum(r[2] for r in rows)/len(rows):>9.2f} {sum(r[3] for r in rows)/len(rows):>9.2f}")


if __name__ == "__main__":
    main()
