"""``bi3d_evaluate``: closed-loop evaluation over a running bi3d stack.

Runs N episodes per task (reset -> observe -> keypose -> plan -> execute until success,
the step limit or an error), then writes a per-task success table (Markdown + JSON) with
seconds per stage, and a bar chart PNG. Seeds start at ``--seed-start`` (default 100000)
so they never overlap the demo seeds a checkpoint was trained on.

    bi3d_evaluate --tasks lift_ball push_box --episodes 5 --out runs/eval
"""

from __future__ import annotations

import argparse
import shlex
import sys
import threading
from pathlib import Path

from tqdm import tqdm

from bi3d.eval.report import markdown_table, write_report
from bi3d.sim.tasks import TASKS
from bi3d_ros.dds import apply_network_defaults

EVAL_SEED_START = 100_000


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=sorted(TASKS), choices=sorted(TASKS),
                        metavar="TASK", help="tasks to evaluate (default: all)")
    parser.add_argument("--episodes", type=int, default=5, help="episodes per task")
    parser.add_argument("--variation", type=int, default=0, help="task variation")
    parser.add_argument("--seed-start", type=int, default=EVAL_SEED_START,
                        help="first seed; episode i of a task uses seed-start + i")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per episode")
    parser.add_argument("--out", type=Path, required=True, help="report directory")
    parser.add_argument("--title", default="closed-loop evaluation")
    parser.add_argument("--require-recorder", action="store_true",
                        help="wait until the recorder subscribes before the first episode")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    apply_network_defaults()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from bi3d_ros.evaluation import StackClient

    rclpy.init()
    client = StackClient()
    executor = SingleThreadedExecutor()
    executor.add_node(client)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    results = []
    try:
        client.wait_for_stack(timeout=120.0, require_recorder=args.require_recorder)
        jobs = [(t, i) for t in args.tasks for i in range(args.episodes)]
        for task, i in tqdm(jobs, desc="episodes", unit="ep"):
            result = client.run_episode(task, args.variation, args.seed_start + i, args.timeout)
            results.append(result)
            # Enum names (SUCCESS, planner:IK_FAILED, ...) first, the text for people after.
            failure = result.failure
            tqdm.write(f"{task} seed {result.seed}: {result.state.name} after {result.steps} "
                       "steps" + (f" ({failure.label}: {failure.text})" if failure else ""))
    except KeyboardInterrupt:
        print("interrupted: reporting the episodes that finished", file=sys.stderr)
    except (TimeoutError, RuntimeError) as err:  # the stack is not (all) up
        print(f"error: {err}", file=sys.stderr)
    finally:
        executor.shutdown()
        client.destroy_node()
        rclpy.try_shutdown()
    if not results:
        return 1
    command = "bi3d_evaluate " + shlex.join(argv if argv is not None else sys.argv[1:])
    summary = write_report(results, args.out, args.title, command)
    print(markdown_table(summary, args.title))
    print(f"report: {args.out / 'results.md'}, {args.out / 'success.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
