"""``bi3d_view_live``: the running stack in Rerun, as ``bi3d_view`` shows a bag.

Subscribes to every bi3d topic (``bi3d_ros.topics.all_topics``, each with its own QoS,
``raw=True`` as the recorder does), decodes each message with the same typestore the bags
are read with, and hands it to ``bi3d_view``'s ``BagLogger``: cameras, fused point cloud,
predicted keyposes and markers, the arms placed by ``/tf``, the statuses, on the receive
time and step timelines. So a live session and its recorded bag look the same.

    bi3d_view_live --save live.rrd --duration 120     # stream into a file, then rerun live.rrd
    bi3d_view_live --web                              # Rerun's web viewer on 127.0.0.1:9090

Ctrl-C (or ``--duration``) stops it; the .rrd is complete up to then.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from bi3d_ros.dds import apply_network_defaults


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bi3d_view_live", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--save", type=Path, metavar="OUT.rrd",
                   help="stream the recording into this file")
    p.add_argument("--web", action="store_true",
                   help="serve Rerun's web viewer on 127.0.0.1 (only) while it runs")
    p.add_argument("--web-port", type=int, default=9090, help="web viewer HTTP port (9090)")
    p.add_argument("--grpc-port", type=int, default=9876,
                   help="port the web viewer reads the recording from (9876)")
    p.add_argument("--duration", type=float, default=0.0,
                   help="stop after this many seconds (0: until Ctrl-C)")
    p.add_argument("--cloud-stride", type=int, default=2, metavar="N",
                   help="keep every N-th pixel per direction in the point cloud")
    p.add_argument("--no-robot", action="store_true", help="end-effector traces only")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.save is None and not args.web:
        parser.error("nothing to do: give --save OUT.rrd and/or --web")
    if args.duration < 0 or args.cloud_stride < 1:
        parser.error("--duration must be >= 0 and --cloud-stride >= 1")
    from bi3d.view import rerun_bag as view
    from bi3d.view import web_server

    if view.rr is None:
        parser.error("rerun-sdk is not installed: pip install 'bi3d[view]'")
    apply_network_defaults()
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node

    from bi3d.data.bags import BagMessage, bi3d_typestore
    from bi3d.types import CAMERA_NAMES
    from bi3d_ros import topics
    from bi3d_ros.runner import message_class

    rec = view.new_recording(f"live-{time.strftime('%Y%m%d-%H%M%S')}")
    layout = view.blueprint(list(CAMERA_NAMES))
    server = None
    if args.save is not None:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(args.save, default_blueprint=layout)
    if args.web:
        # The CLI binds loopback only (the SDK's own servers bind every interface).
        server = web_server.start_web_server([], args.web_port, args.grpc_port)
        time.sleep(1.0)  # let it listen before the stream connects
        rec.connect_grpc(f"rerun+http://127.0.0.1:{args.grpc_port}/proxy",
                         default_blueprint=layout)
        print(f"web viewer: {web_server.web_url(args.web_port, args.grpc_port)}", flush=True)
    logger = view.BagLogger(rec, view.ViewOptions(cloud_stride=args.cloud_stride,
                                                  bounds=view.DEFAULT_BOUNDS,
                                                  robot=not args.no_robot),
                            joint_states_topic=True, tf_topic=True)
    store = bi3d_typestore()
    rclpy.init()
    node = Node("view_live", namespace=topics.NAMESPACE)
    counts: dict[str, int] = {}

    def on_message(topic: str, type_name: str):
        def callback(cdr: bytes) -> None:
            stamp = node.get_clock().now().nanoseconds
            try:
                msg = store.deserialize_cdr(bytes(cdr), type_name)
            except Exception as err:  # a peer with another definition: say it, go on
                node.get_logger().warning(f"{topic}: cannot decode {type_name}: {err}",
                                          throttle_duration_sec=5.0)
                return
            logger.log(BagMessage(topic, type_name, stamp, bytes(cdr), msg))
            counts[topic] = counts.get(topic, 0) + 1
        return callback

    for spec in topics.all_topics():
        name = node.resolve_topic_name(spec.name)
        node.create_subscription(message_class(spec.type_name), spec.name,
                                 on_message(name, spec.type_name), spec.qos, raw=True)
    print(f"bi3d_view_live: listening on {len(topics.all_topics())} topics", flush=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + args.duration if args.duration > 0 else None
    try:
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rec.flush()
        node.destroy_node()
        rclpy.try_shutdown()
        total = sum(counts.values())
        print(f"bi3d_view_live: {total} messages on {len(counts)} topics; steps 0.."
              f"{logger.summary.last_step}; {len(logger.summary.skipped)} skipped"
              + (f" -> {args.save}" if args.save else ""))
        if server is not None:
            try:  # keep serving what was logged until Ctrl-C
                print("serving the recording; Ctrl-C to stop", flush=True)
                server.wait()
            except KeyboardInterrupt:
                web_server.stop_web_server(server)
        rec.disconnect()
    return 0


if __name__ == "__main__":
    sys.exit(main())
