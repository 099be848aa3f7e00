"""A test-side rclpy participant: publish to and collect from the nodes under test.

It runs in its own Context with an executor thread, so each test gets a clean graph view.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from typing import Any

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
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
            return answer(client.call_async(request), name, timeout)
        finally:
            self.node.destroy_client(client)

    def parameters(self, node_name: str, timeout: float = 30.0) -> ParameterClient:
        """Clients of ``node_name``'s parameter services, created and discovered now."""
        return ParameterClient(self, node_name, timeout)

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


def answer(future: Any, name: str, timeout: float) -> Any:
    """The result of a service call's ``future`` (the probe's executor thread completes it)."""
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise AssertionError(f"service {name} did not answer in {timeout} s")
        time.sleep(0.02)
    return future.result()


class ParameterClient:
    """get / set the parameters of one node over its parameter services. The clients stay
    open, so a call made while the node is busy waits on the node, not on discovery."""

    def __init__(self, probe: TopicProbe, node_name: str, timeout: float = 30.0) -> None:
        self._node = probe.node
        self.name = node_name if node_name.startswith("/") else f"{topics.NAMESPACE}/{node_name}"
        self._get = self._node.create_client(GetParameters, f"{self.name}/get_parameters")
        self._set = self._node.create_client(SetParameters, f"{self.name}/set_parameters")
        for client in (self._get, self._set):
            if not client.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f"{client.srv_name} not available after {timeout} s")

    def get(self, *names: str, timeout: float = 60.0) -> dict[str, Any]:
        response = answer(self._get.call_async(GetParameters.Request(names=list(names))),
                          f"{self.name}/get_parameters", timeout)
        return {n: parameter_value_to_python(v)
                for n, v in zip(names, response.values, strict=True)}

    def set_async(self, **values: Any) -> Any:
        """Send a set_parameters request; returns its future (``answer`` waits for it)."""
        request = SetParameters.Request(
            parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in values.items()])
        return self._set.call_async(request)

    def set(self, timeout: float = 60.0, **values: Any) -> SetParametersResult:
        """Set ``values`` (one parameter per call in practice); the node's result for the
        first."""
        results = answer(self.set_async(**values), f"{self.name}/set_parameters",
                         timeout).results
        return results[0]
