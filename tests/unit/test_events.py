"""Scenario events (maglev_ros.events): a node's schedule hands out each event once, in time
order, when its time has come; a copy of a known event is ignored, a different event under a
known id refused, a new run replaces the old one's pending events; malformed events are refused
naming the field and what is allowed."""

import pytest

from maglev_ros import events as ev


def E(id, t, node="controller", kind="parameter", name="setpoint.z", value=1e-4, run="r1"):
    return ev.Event(run, id, node, t, kind, name if kind == "parameter" else "",
                    value if kind == "parameter" else None)


def test_due_events_come_once_each_in_time_order():
    s = ev.Schedule("controller")
    for e in (E(2, 300), E(0, 100), E(1, 100), E(3, 200)):
        assert s.add(e)
    assert s.next_t_ns == 100
    assert s.due(99) == []
    assert [e.id for e in s.due(100)] == [0, 1]  # ties in id order
    assert [e.id for e in s.due(1000)] == [3, 2]
    assert s.due(10_000) == [] and len(s) == 0 and s.applied == 4


def test_a_resent_event_is_ignored_and_a_conflicting_one_refused():
    s = ev.Schedule("controller")
    assert s.add(E(0, 100))
    assert not s.add(E(0, 100))  # the same event again (a resend)
    with pytest.raises(ValueError, match="id = 0 .*already used"):
        s.add(E(0, 200))
    assert len(s) == 1


def test_a_new_run_replaces_the_pending_events():
    s = ev.Schedule("controller")
    s.add(E(0, 100))
    s.add(E(1, 200))
    s.add(E(0, 500, run="r2"))
    assert [(e.run, e.t_ns) for e in s.due(10**9)] == [("r2", 500)]


def test_json_round_trip_and_refusals_name_the_field():
    e = E(4, 123, value=[1, 2])
    assert ev.from_json(e.to_json()) == e
    assert ev.Event("r", 1, "controller", 5, "levitate").kind == "levitate"
    for text, words in [
        ("{", "not JSON"),
        ("[1]", "a JSON object"),
        ('{"run": "r", "id": 1, "node": "controller", "t_ns": 1, "kind": "levitate", "x": 1}',
         "unknown fields"),
        ('{"run": "r", "id": -1, "node": "controller", "t_ns": 1, "kind": "levitate"}', "id = -1"),
        ('{"run": "r", "id": 1, "node": "pump", "t_ns": 1, "kind": "levitate"}', "node = 'pump'"),
        ('{"run": "r", "id": 1, "node": "plant", "t_ns": 1, "kind": "levitate"}',
         "the controller's"),
        ('{"run": "r", "id": 1, "node": "plant", "t_ns": 1.5, "kind": "parameter", '
         '"name": "a", "value": 1}', "t_ns = 1.5"),
        ('{"run": "r", "id": 1, "node": "plant", "t_ns": 1, "kind": "parameter", '
         '"name": "a", "value": null}', "value = None"),
        ('{"run": "r", "id": 1, "node": "plant", "t_ns": 1, "kind": "parameter", '
         '"name": "a", "value": [1, "b"]}', "value = [1, 'b']"),
        ('{"run": "", "id": 1, "node": "plant", "t_ns": 1, "kind": "land"}', "run = ''"),
    ]:
        with pytest.raises(ValueError, match=None) as err:
            ev.from_json(text)
        assert words in str(err.value), (text, str(err.value))


def test_a_schedule_takes_only_its_nodes_events():
    with pytest.raises(ValueError, match="'driver'"):
        ev.Schedule("driver").add(E(0, 1))
    with pytest.raises(ValueError, match="node = 'pump'"):
        ev.Schedule("pump")
