#!/usr/bin/env python3
"""Strong-scaling model of a distributed spall run, from measured runs.

Usage: scaling_model.py ONE_RANK_DIR DIR_2 [DIR_3 ...]

Each DIR is the --out folder of the same scene run on 1, 2, 3, ... ranks
(`mpirun -n P spall run SCENE --threads 1 --out DIR`); the README's
"Scaling" section lists the runs it was fitted to. From the one-rank run it
takes the work (Lagrange and interlevel time, split over the levels by their
cell updates) and the replicated part (the regrid, much of which every rank
repeats: the new level's metadata for every patch and the clustering;
counted whole, an upper bound; output is left out); from the multi-rank runs the
communication counts per coarse step that summary.json's "distribution"
block reports (all-gathers, exchanges, their messages and bytes per rank).
It checks the fitted count model against every measured rank count, then
predicts the time per step and the strong-scaling efficiency
E(P) = T(1) / (P T(P)) at larger P on a stated network, for this problem
and for the same problem with k times the cells (same patch size: k times
the patches).

The network: latency ALPHA per message or per round of a collective, and
bandwidth BETA per rank. The all-gathers cost ceil(log2 P) rounds; an
exchange as implemented today (an all-to-all of byte counts, then of the
messages) posts P - 1 (mostly empty) messages per rank, which the model
charges ALPHA_POST each; a sparse exchange that only talks to its
neighbours (NBX, Hoefler et al. 2010) would cost 2 ceil(log2 P) rounds of a
non-blocking barrier instead. Both are printed.
"""

import json
import math
import sys

ALPHA = 1.5e-6  # s: small-message MPI latency on an InfiniBand cluster
BETA = 12e9  # bytes/s per rank: HDR-class link
ALPHA_POST = 0.2e-6  # s: cost of posting one empty message of an all-to-all


def load(path):
    with open(f"{path}/summary.json") as f:
        return json.load(f)


def level_shares(s, ratio):
    """Each level's share of the cell updates (cells x steps per coarse step)."""
    cells = s["cells"]["per_level"]
    w = [c * ratio**l for l, c in enumerate(cells)]
    return [x / sum(w) for x in w]


def imbalance(patches, p):
    """Most patches on a rank over the mean, for equal patches dealt evenly."""
    return max(1.0, math.ceil(patches / p) * p / patches)


def main(argv):
    if len(argv) < 3:
        sys.exit(__doc__)
    one = load(argv[1])
    runs = [load(d) for d in argv[2:]]
    ratio = int(one.get("ratio", 0)) or 3
    steps = one["cycles"]
    t = one["timers"]
    work = t["lagrange_s"] + t["remap_s"] + t["interlevel_s"]
    replicated = t["regrid_s"]
    serial_io = t["io_s"]
    # Output (rank 0's files) is left out, as in the paper's study.
    t1 = (work + replicated) / steps
    shares = level_shares(one, ratio)
    patches = one["patches"]["per_level"]

    # Counts per coarse step from the multi-rank runs.
    meas = []
    for s in runs:
        d = s["distribution"]
        c = d["comm"]
        n = len(c)
        st = d["steps"]
        ag = c[0]["all_gathers"] / st
        ex = c[0]["exchanges"] / st
        ex_bytes = sum(x["exchange_bytes_per_step"] for x in c)
        ex_msgs = sum(x["exchange_messages_per_step"] for x in c) / n
        ag_bytes = sum(x["bytes_per_step"] - x["exchange_bytes_per_step"] for x in c) / n
        meas.append((n, ag, ex, ex_bytes, ex_msgs, ag_bytes, d["imbalance"]))
    meas.sort()
    n_ag = sum(m[1] for m in meas) / len(meas)
    n_ex = sum(m[2] for m in meas) / len(meas)
    # Total exchange bytes per step grow as a power of P (more cut faces);
    # least squares in log space over the measured rank counts.
    xs = [math.log(m[0]) for m in meas]
    ys = [math.log(m[3]) for m in meas]
    xm, ym = sum(xs) / len(xs), sum(ys) / len(ys)
    e = sum((x - xm) * (y - ym) for x, y in zip(xs, ys)) / max(
        sum((x - xm) ** 2 for x in xs), 1e-300
    )
    b0 = math.exp(ym - e * xm)
    all_patches = sum(patches)
    # Every patch boundary remote: the volume at P = the patch count.
    cap = b0 * all_patches**e
    # Neighbour messages per rank: bounded by the patches' adjacency; the
    # largest measured mean.
    nb = max(m[4] for m in meas)
    m_ag = max(m[5] / max((m[0] - 1) * n_ag, 1e-300) for m in meas)

    def ex_total(p, k=1.0):
        return min(b0 * p**e * math.sqrt(k), cap * k)

    print(f"one rank: {t1 * 1e3:.2f} ms per coarse step ({steps} steps; work {work:.2f} s, "
          f"replicated regrid {replicated:.2f} s, rank-0 output {serial_io:.2f} s)")
    print(f"level shares of the work {[round(x, 3) for x in shares]}, patches per level {patches}")
    print(f"fitted: {n_ag:.1f} all-gathers and {n_ex:.1f} exchanges per step; exchange bytes "
          f"(all ranks) {b0:.0f} P^{e:.2f} per step, capped at {cap:.3g}; neighbour messages per "
          f"rank {nb:.1f}; all-gather payload {m_ag:.0f} bytes per rank")
    print()
    print("check of the count model against the measured runs:")
    print("| ranks | exchange bytes/step (all ranks), measured | model | imbalance per level, measured | model |")
    print("|---|---|---|---|---|")
    for n, _, _, b, _, _, imb in meas:
        model_imb = [round(imbalance(pp, n), 2) for pp in patches]
        print(f"| {n} | {b:.3g} | {ex_total(n):.3g} | {[round(x, 2) for x in imb]} | {model_imb} |")

    two = [s for s in runs if len(s["distribution"]["comm"]) == 2]
    if two:
        w1, w2 = one["wall_s"], two[0]["wall_s"]
        print()
        print(f"measured on this machine: 1 rank {w1:.2f} s, 2 ranks {w2:.2f} s wall: "
              f"speedup {w1 / w2:.2f}, efficiency {w1 / (2 * w2):.2f}")

    def t_of(p, k=1.0, nbx=False, parallel_clustering=False):
        comp = sum(work / steps * k * sh * imbalance(pp * k, p) / p for sh, pp in zip(shares, patches))
        rounds = math.ceil(math.log2(p)) if p > 1 else 0
        ag = n_ag * (rounds * ALPHA + (p - 1) * m_ag / BETA) if p > 1 else 0.0
        if p == 1:
            exc = 0.0
        elif nbx:
            exc = n_ex * 2 * rounds * ALPHA + nb * ALPHA + ex_total(p, k) / p / BETA
        else:
            exc = n_ex * (rounds * ALPHA + (p - 1) * ALPHA_POST) + nb * ALPHA + ex_total(p, k) / p / BETA
        rep = (0.0 if parallel_clustering else replicated) / steps * k
        if parallel_clustering:
            # The regrid spread like the rest of the work (metadata for own
            # patches only, a parallel clustering as in Gunney et al. 2006).
            comp += replicated / steps * k / p
        return comp + rep + ag + exc

    print()
    print(f"prediction (latency {ALPHA * 1e6:.1f} us, bandwidth {BETA / 1e9:.0f} GB/s per rank):")
    print("| problem | cells | ranks | ms per step | efficiency | with neighbour (NBX) exchanges | and the regrid spread |")
    print("|---|---|---|---|---|---|---|")
    cells = sum(one["cells"]["per_level"])
    for k in [1, 16, 256]:
        base = t_of(1, k)
        for p in [2, 8, 16, 128, 1024]:
            tp, tq = t_of(p, k), t_of(p, k, nbx=True)
            tr = t_of(p, k, nbx=True, parallel_clustering=True)
            print(
                f"| x{k} | {cells * k} | {p} | {tp * 1e3:.3f} | {base / (p * tp):.2f} "
                f"| {base / (p * tq):.2f} | {base / (p * tr):.2f} |"
            )


if __name__ == "__main__":
    main(sys.argv)
