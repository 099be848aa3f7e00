"""A test-side rclpy participant: publish to and collect from the nodes under test.

It runs in its own Context with an executor thread, so each test gets a clean graph view.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from bi3d_ros import topics


class TopicProbe:
    def __init__(self, name: str = "test_probe") -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, namespace=topics.NAMESPACE, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[Any]] = defaultdict(list)
        self._lock = threading.Lock()
        self._publishers: dict[str, Any] = {}
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down between the check and the spin
                return

    def subscribe(self, msg_type: type, topic: str, qos: QoSProfile) -> None:
        def collect(msg: Any) -> None:
            with self._lock:
                self.received[topic].append(msg)
        self.node.create_subscription(msg_type, topic, collect, qos)

    def publisher(self, msg_type: type, topic: str, qos: QoSProfile):
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(msg_type, topic, qos)
        return self._publishers[topic]

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 60.0) -> Any:
        """Call a service (waiting for it to appear) and return the response."""
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f"service {name} not available after {timeout} s")
            future = client.call_async(request)
            deadline = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > deadline:
                    raise AssertionError(f"service {name} did not answer in {timeout} s")
                time.sleep(0.02)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def messages(self, topic: str) -> list[Any]:
        with self._lock:
            return list(self.received[topic])

    def wait_for_subscribers(self, topic: str, timeout: float = 30.0) -> None:
        pub = self._publishers[topic]
        deadline = time.monotonic() + timeout
        while pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise AssertionError(f"no subscriber on {topic} after {timeout} s")
            time.sleep(0.05)

    def wait_for_messages(self, topic: str, count: int = 1, timeout: float = 30.0) -> list[Any]:
        deadline = time.monotonic() + timeout
        while len(self.messages(topic)) < count:
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"got {len(self.messages(topic))} of {count} messages on {topic} "
                    f"in {timeout} s")
            time.sleep(0.05)
        return self.messages(topic)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5)
