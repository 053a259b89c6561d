"""A blade board that runs its blade's observer (on-board processing).

README "On-board processing". The board has its own samples; it takes the shaft boards'
from their replies, which it hears on the shared half-duplex databus (every node hears
every talker); it measures Ω from the rev-start flag of the hub's sample command
(opcode ``T`` on a rev's first trigger: the toggle the host-side observer reads from
the hub's 1/rev channel) and the sample interval from its own timer, latched when its
A/D starts (same rate as the hub's). The update takes ``observer_compute_s`` (dsPIC
cycles at its clock) from the last shaft byte heard; its reply, β and β̇ in fixed point,
leaves at the later of that and the usual request handling and turnaround.

With sequence numbers (``packets.sequence``) it takes a shaft board's samples only if
they carry its own sequence number.
"""

from __future__ import annotations

import math

from latency_model.clock import timer_ticks
from latency_model.components.board import Board
from latency_model.components.specs import BoardSpec
from latency_model.packets import encode_estimate


class ComputingBoard(Board):
    """A :class:`~latency_model.components.board.Board` that replies with its observer's estimate.

    Parameters
    ----------
    env, bus, source, frames
        As for :class:`~latency_model.components.board.Board`.
    spec : BoardSpec
        With ``peers`` (the shaft boards it hears: board index and reply layout) and
        ``observer_compute_s`` (the update's time on its dsPIC [s]).
    observer : KinematicObserver or None
        Its blade's observer (``board_update``, ``timer_hz``); None in a timing-only run
        (the estimate is then NaN, sent as the no-estimate code).

    Attributes
    ----------
    compute_s : float
        The observer update's time on the board [s].
    """

    COMPUTES = True

    def __init__(self, env, spec: BoardSpec, *, bus, source, frames, observer=None):
        super().__init__(env, spec, bus=bus, source=source, frames=frames)
        self.observer = observer
        self._peer_layouts = {lay.sender_id: (j, lay) for j, lay in spec.peers}
        self._peer_id_at = len(spec.peers[0][1].preamble) - 1
        self._items = {j: [0] * lay.n_items for j, lay in spec.peers}
        self._peer_heard_s = float("-inf")
        self._toggle = False
        self._timer = 0
        self.compute_s = spec.observer_compute_s

    def _listen(self) -> None:
        """Attach to the bus: the hub's commands, every one (to hear the requests to its
        peers too), and its peers' replies."""
        self.bus.attach(self.name, self._on_rx, hears={"hub"} | {lay.name for _, lay in self.spec.peers})

    def _on_rx(self, ev) -> None:
        """Receive interrupt: a hub command, or a shaft board's reply."""
        if ev.route.talker == "hub":
            Board._on_rx(self, ev)
            return
        data = ev.received_data() if ev.corrupted else ev.data
        if self.alive and data:
            self._peer_reply(data)

    def _sampled(self, rev_start: bool, t0_s: float) -> None:
        """Latch the rev toggle and the sample timer with the A/D start (``t0_s`` [s])."""
        if self.observer is not None:
            if rev_start:
                self._toggle = not self._toggle
            self._timer = timer_ticks(t0_s, self.observer.timer_hz)

    def _reply(self, rec, now: float, ready_s: float) -> None:
        """The observer update, then its estimate: it starts when the shaft samples are in."""
        done = self._peer_heard_s + self.isr_latency_s + self.compute_s
        if done > ready_s:
            ready_s = done
        items = self._items
        items[self.index] = self._counts
        est = ((math.nan, math.nan) if self.observer is None  # timing only: no physics to estimate
               else self.observer.board_update(rec, self._toggle, self._timer, items))
        self.bus.send(self._reply_route, self.layout.encode(encode_estimate(*est), 0, self._seq), ready_s, 0.0,
                      rec, now)

    def _peer_reply(self, data: bytes) -> None:
        """A shaft board's reply, heard on the databus: keep its samples if it checks."""
        if len(data) <= self._peer_id_at:
            return
        peer = self._peer_layouts.get(data[self._peer_id_at])
        if peer is None:
            return
        j, lay = peer
        if lay.check_ok(data) and (not self.sequence or lay.sequence_of(data) == self._seq):
            self._items[j] = lay.decode(data)[0]
            self._peer_heard_s = self.env.now
