"""maglev_tools.process.Client's service calls: one client per service, kept between calls; a
service nobody offers and one that never answers end in a TimeoutError naming it, within the
timeout; the answer to a request that timed out is not handed to a later call."""

import contextlib
import threading
import time

import pytest
import rclpy
import rclpy.client
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

from maglev_tools import process


@pytest.fixture
def client_and_server(context):
    """A Client in namespace /pc and a server node beside it (not spun until a test says)."""
    client = process.Client("pc_test", namespace="/pc", context=context)
    server = rclpy.create_node("pc_server", namespace="/pc", context=context)
    yield client, server
    server.destroy_node()
    client.close()


def _counting_service(server, name):
    """A Trigger service ``name`` on ``server`` whose answers are numbered; the list of calls."""
    served = []

    def answer(request, response):
        served.append(1)
        response.success, response.message = True, f"answer {len(served)}"
        return response
    server.create_service(Trigger, name, answer)
    return served


@contextlib.contextmanager
def _spinning(server):
    """Spin ``server`` in a thread of its own while the block runs."""
    stop = threading.Event()

    def spin():
        ex = SingleThreadedExecutor(context=server.context)
        ex.add_node(server)
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.01)
        ex.remove_node(server)
    thread = threading.Thread(target=spin)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def test_calls_reuse_one_client_per_service_and_get_each_answer(client_and_server):
    client, server = client_and_server
    _counting_service(server, "/pc/ping")
    with _spinning(server):
        messages = [client.trigger("ping", timeout_s=10.0).message for _ in range(3)]
    assert messages == ["answer 1", "answer 2", "answer 3"]
    assert len([c for c in client.node.clients if c.srv_name == "/pc/ping"]) == 1


def test_a_service_nobody_offers_times_out_naming_it(client_and_server):
    client, _ = client_and_server
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match="service /pc/nobody is not available"):
        client.trigger("nobody", timeout_s=0.5)
    assert time.monotonic() - t0 < 5.0  # the timeout, not a fixed wait of its own


def test_a_request_left_unanswered_times_out_and_its_late_answer_reaches_no_later_call(
        client_and_server, monkeypatch):
    client, server = client_and_server
    served = _counting_service(server, "/pc/slow")
    futures = []
    call_async = rclpy.client.Client.call_async

    def recording(self, request):
        futures.append(call_async(self, request))
        return futures[-1]
    monkeypatch.setattr(rclpy.client.Client, "call_async", recording)
    # the server is not spun: the request waits unanswered
    with pytest.raises(TimeoutError, match="service /pc/slow did not answer in 0.5 s"):
        client.trigger("slow", timeout_s=0.5)
    with _spinning(server):  # it answers both requests in order: the call gets its own
        r = client.trigger("slow", timeout_s=10.0)
    assert r.message == "answer 2" and len(served) == 2
    # the first request's answer came too, and was dropped: its future was given up
    assert len(futures) == 2 and not futures[0].done()


def _refusing_levitate(server, refusals):
    """A controller/levitate that refuses the first ``refusals`` calls (as the controller does
    while it still releases the coils after a trip); the list of calls."""
    served = []

    def answer(request, response):
        served.append(1)
        response.success = len(served) > refusals
        response.message = "levitating" if response.success else "releasing the coils"
        return response
    server.create_service(Trigger, "/pc/controller/levitate", answer)
    return served


def test_levitate_asks_again_until_the_controller_accepts(client_and_server):
    client, server = client_and_server
    served = _refusing_levitate(server, refusals=3)
    with _spinning(server):
        res = client.levitate(timeout_s=30.0, retry_s=0.01)
    assert res.success and res.message == "levitating" and len(served) == 4


def test_levitate_gives_the_last_refusal_once_its_time_is_over(client_and_server):
    client, server = client_and_server
    served = _refusing_levitate(server, refusals=10**6)
    with _spinning(server):
        res = client.levitate(timeout_s=0.3, retry_s=0.05)
    assert not res.success and res.message == "releasing the coils"
    assert 2 <= len(served) < 100  # asked again, then given up
