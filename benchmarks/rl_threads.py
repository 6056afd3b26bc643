"""How fast one RL agent trains on one torch thread against two, in the same run.

    python benchmarks/rl_threads.py [--method QR-DQN] [--env MountainCar-v0] [--steps 4000]
                                    [--hidden 16,16]

Step 04 trains one agent per core. numba's OpenMP threading layer, launched by the solve
check, used to reset OpenMP's thread count to 2, which torch reads, so agents after their
first chunk trained on two torch threads beside another worker (``baselines.train_agent``
now sets one thread before every chunk). This times ``--steps`` training steps (after the
pool's random ``learning_starts``) of one fresh agent per thread count, with the other
core as it is (busy in step 04: run it beside a second copy to see that case).
"""

from __future__ import annotations

import argparse
import time

from sigqd_utils.methods import baselines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="QR-DQN")
    ap.add_argument("--env", default="MountainCar-v0")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--hidden", default="16,16", help="hidden widths, e.g. 256,256")
    args = ap.parse_args()
    import torch

    hidden = tuple(int(h) for h in args.hidden.split(","))
    cap = 10 * args.steps  # the schedules as in a long training
    print(f"{args.method} {'x'.join(map(str, hidden))} on {args.env}, {args.steps} steps")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        model = baselines.make_model(args.method, 0, args.env, hidden)
        # past the random steps, to a whole 16-step rollout (the zoo's DQN/QR-DQN train_freq)
        baselines.learn_chunk(model, getattr(model, "learning_starts", 0) + 24, cap)
        t0 = time.perf_counter()
        baselines.learn_chunk(model, args.steps, cap)
        print(f"  {threads} torch thread(s): {args.steps / (time.perf_counter() - t0):8.0f} "
              f"steps/s")


if __name__ == "__main__":
    main()
