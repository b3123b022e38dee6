"""Publish-to-answer latency of the plant's samples: sample k is answered by the first
delivered-current message received after it was published; on time when it came less than one
period after the sample (docs/interface.md, "Plant")."""

from __future__ import annotations

from array import array

import numpy as np


class AnswerTiming:
    """The samples' publish times and answer latencies [ns]; ``values()`` the window's figures
    for /diagnostics, ``save`` all of them for ``maglev bench``."""

    def __init__(self, period_s: float, keep: bool = False) -> None:
        self.period_ns = int(round(period_s * 1e9))
        self.pending_ns = None  # publish time of the unanswered sample
        self.keep = keep
        self.t_pub = array("q")
        self.latency = array("q")
        self.window: list = []
        self.window_unanswered = 0

    def published(self, t_ns: int) -> None:
        if self.pending_ns is not None:  # the last sample got no answer
            self.window_unanswered += 1
            if self.keep:
                self.latency.append(-1)
        self.pending_ns = t_ns
        if self.keep:
            self.t_pub.append(t_ns)

    def answered(self, received_ns: int) -> None:
        t = self.pending_ns
        if t is None or received_ns < t:
            return  # not an answer to the pending sample
        self.pending_ns = None
        lat = received_ns - t
        self.window.append(lat)
        if self.keep:
            self.latency.append(lat)

    def values(self):
        """Figures of the samples answered since the last call; starts a new window."""
        w = sorted(self.window)
        n = len(w) + self.window_unanswered
        out = {"answered_samples": len(w), "unanswered_samples": self.window_unanswered}
        if w:
            on_time = sum(1 for v in w if v < self.period_ns)
            p99 = w[min(len(w) - 1, (99 * len(w)) // 100)]
            out.update({"answer_latency_p50_us": f"{w[len(w) // 2] * 1e-3:.1f}",
                        "answer_latency_p99_us": f"{p99 * 1e-3:.1f}",
                        "answer_latency_max_us": f"{w[-1] * 1e-3:.1f}",
                        "on_time_pct": f"{100.0 * on_time / n:.2f}"})
        self.window = []
        self.window_unanswered = 0
        return out

    def save(self, path: str) -> None:
        n = len(self.t_pub)
        lat = list(self.latency) + [-1] * (n - len(self.latency))
        np.save(path, np.column_stack([np.frombuffer(self.t_pub, dtype=np.int64),
                                       np.array(lat[:n], dtype=np.int64)])
                if n else np.zeros((0, 2), dtype=np.int64))
