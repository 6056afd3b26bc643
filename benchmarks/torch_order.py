"""In which order does torch's CPU Linear add up a float32 layer? (issue 37, item 4: actors that
act as they were trained)

    python benchmarks/torch_order.py [--rows 20000]

An SB3 actor (TD3's 3 -> 16 -> 16 -> 1, ReLU) computes in float32; the engine computes it in
float64 from the float32 weights. For each layer of a seeded actor this prints the share of
outputs that equal torch's, bit for bit, for a batch of ``--rows`` observations and for one
observation at a time (as ``predict`` on one environment sends them), under candidate orders:

- ``float64``: the engine's today (bias first, the inputs in order, in float64, then rounded);
- ``f32 sequential``: float32 multiply and add, the inputs in order, then the bias;
- ``f32 fma``: a fused multiply-add chain over the inputs from the first product (emulated
  exactly enough in float64: a float32 product is exact there), then the bias;
- ``f32 fma 8 lanes``: eight such chains side by side, summed as a halving tree, then the bias;
- and the family of 120 they belong to (``family``, ``NAMED``): the inputs split over 1, 2,
  4, 8 or 16 accumulators, strided (input i to accumulator i mod n) or in contiguous blocks,
  each a chain of float32 adds of rounded products or of fused multiply-adds, the
  accumulators summed as a halving tree, adjacent pairs or in order, the bias added last or
  as accumulator 0's first term;
  the table shows the family's best for each way of calling.

Writes ``benchmarks/results/torch_order.json`` and ``.md``, with the CPU kind: the answer
is the CPU's (MKL and oneDNN pick their kernels by instruction set).
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np
import torch

from sigqd_utils.plumbing.provenance import machine_kind, write_text

RESULTS = Path(__file__).parent / "results"
SIZES = (3, 16, 16, 1)  # Pendulum's TD3 actor at the pinned 16 x 16


def _round(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).astype(np.float32)


# the named candidates of the module docstring, as members of ``family``
NAMED = {"f32 sequential": "1 strided, mul+add, halving, bias last",
         "f32 fma": "1 strided, fma, halving, bias last",
         "f32 fma 8 lanes": "8 strided, fma, halving, bias last"}


def orders(x: np.ndarray, w: np.ndarray, b: np.ndarray, candidates: dict) -> dict:
    """The engine's float64 result of x (N, K) @ w.T (K -> M) + b and the named float32
    candidates picked from ``candidates`` (``family``'s) -> {name: (N, M)}."""
    engine = _round(b.astype(np.float64) + x.astype(np.float64) @ w.astype(np.float64).T)
    return {"float64": engine, **{name: candidates[member] for name, member in NAMED.items()}}


def _sum(values: list, pairing: str) -> np.ndarray:
    """float32 accumulators summed as a halving tree, adjacent pairs or in order."""
    values = list(values)
    while len(values) > 1:
        if pairing == "in order":
            values = [_round(values[0] + values[1].astype(np.float64))] + values[2:]
        elif pairing == "halving":
            h = len(values) // 2
            values = [_round(values[j] + values[j + h].astype(np.float64)) for j in range(h)] \
                + values[2 * h:]
        else:  # adjacent
            values = [_round(values[j] + values[j + 1].astype(np.float64))
                      for j in range(0, len(values) - 1, 2)] + values[len(values) // 2 * 2:]
    return values[0]


def family(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> dict:
    """More candidate float32 orders of x (N, K) @ w.T + b -> {name: (N, M)}: accumulators x
    split x products x pairing x bias placement (module docstring)."""
    xd, wd, k = x.astype(np.float64), w.astype(np.float64), x.shape[1]
    products = _round(xd[:, None, :] * wd[None])  # (N, M, K), each product rounded
    out = {}
    for n, split, fused, pairing, bias in itertools.product(
            (1, 2, 4, 8, 16), ("strided", "blocks"), (False, True),
            ("halving", "adjacent", "in order"), ("last", "first")):
        size = -(-k // n)
        groups = [list(range(a, k, n)) if split == "strided" else
                  list(range(a * size, min(k, (a + 1) * size))) for a in range(min(n, k))]
        accs = []
        for a, group in enumerate(g for g in groups if g):
            acc = np.broadcast_to(b, products.shape[:2]) if bias == "first" and a == 0 else None
            for i in group:
                if acc is None:
                    acc = products[:, :, i]
                elif fused:
                    acc = _round(acc.astype(np.float64) + xd[:, None, i] * wd[None, :, i])
                else:
                    acc = _round(acc.astype(np.float64) + products[:, :, i])
            accs.append(acc)
        total = _sum(accs, pairing)
        if bias == "last":
            total = _round(total.astype(np.float64) + b)
        name = f"{n} {split}, {'fma' if fused else 'mul+add'}, {pairing}, bias {bias}"
        out[name] = total
    return out


def measure(rows: int) -> list[dict]:
    """Each layer's share of outputs equal to torch's, per order, batch and one at a time."""
    torch.manual_seed(0)
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, rows)
    x = np.stack([np.cos(theta), np.sin(theta), rng.uniform(-8, 8, rows)], 1).astype(np.float32)
    out = []
    for layer, (n_in, n_out) in enumerate(zip(SIZES[:-1], SIZES[1:])):
        lin = torch.nn.Linear(n_in, n_out)
        w, b = lin.weight.detach().numpy(), lin.bias.detach().numpy()
        with torch.no_grad():
            batch = lin(torch.as_tensor(x)).numpy()
            single = torch.cat([lin(torch.as_tensor(r[None])) for r in x]).numpy()
        candidates = family(x, w, b)
        for name, ours in orders(x, w, b, candidates).items():
            out.append(dict(layer=layer, inputs=n_in, order=name,
                            batch=float(np.mean(ours == batch)),
                            one_at_a_time=float(np.mean(ours == single))))
        others = {name: (float(np.mean(v == batch)), float(np.mean(v == single)))
                  for name, v in candidates.items()}
        for way, pick in (("batch", 0), ("one at a time", 1)):
            name = max(others, key=lambda n: others[n][pick])
            out.append(dict(layer=layer, inputs=n_in,
                            order=f"family's best {way} ({len(others)}): {name}",
                            batch=others[name][0], one_at_a_time=others[name][1]))
        x = np.maximum(batch, np.float32(0))  # the next layer's input: ReLU of torch's own
    return out


def markdown(rows: list[dict], cpu: str, n: int) -> str:
    lines = ["| layer (inputs) | order | equal to torch, batch | one observation at a time |",
             "|---|---|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['layer']} ({r['inputs']}) | {r['order']} | {r['batch']:.1%} | "
                     f"{r['one_at_a_time']:.1%} |")
    return "\n".join(lines) + (f"\n\nShares of a layer's float32 outputs bit for bit equal to "
                               f"torch {torch.__version__}'s `Linear` on {n:,} observations, "
                               f"one thread; {cpu} (`python benchmarks/torch_order.py`).\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=20_000)
    args = ap.parse_args(argv)
    rows, cpu = measure(args.rows), machine_kind()
    write_text(RESULTS / "torch_order.json", json.dumps(dict(cpu=cpu, rows=rows), indent=1) + "\n")
    write_text(RESULTS / "torch_order.md", markdown(rows, cpu, args.rows))
    print(markdown(rows, cpu, args.rows))


if __name__ == "__main__":
    main()
