"""Failed amplifier channels (maglev_driver.channel_check): a channel that delivers nothing,
or stops following, against its command for five answers in a row is found; one that follows
with a healthy amplifier's first-order lag and slew limit never is."""

import numpy as np

from maglev_driver.channel_check import ChannelCheck
from maglev_description.machine import COIL_NAMES, DEFAULT
from maglev_driver.amplifier import AmplifierConfig, SimulatedAmplifierBank


def commands(n, seed=0):
    """Commands like a levitated loop's during steps: the hover currents plus a smooth random
    walk and a 0.5 A step every 100 answers."""
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(0, 0.005, (n, len(COIL_NAMES))), axis=0)
    steps = 0.5 * ((np.arange(n) // 100) % 2)[:, None]
    return np.clip(0.77 + walk + steps, -2, 2)


def test_a_healthy_amplifier_is_never_flagged():
    bank = SimulatedAmplifierBank(AmplifierConfig.from_machine(DEFAULT))
    bank.open()
    bank.enable()
    chk = ChannelCheck(COIL_NAMES)
    for cmd in commands(20000):
        bank.write(cmd)
        bank.advance(1e-3)
        assert chk.update(cmd, bank.read()) == []


def test_an_open_coil_and_a_stuck_amplifier_are_found_after_five_answers():
    bank = SimulatedAmplifierBank(AmplifierConfig.from_machine(DEFAULT))
    bank.open()
    bank.enable()
    chk = ChannelCheck(COIL_NAMES)
    found = []
    for k, cmd in enumerate(commands(400)):
        if k == 50:
            bank.inject("H", "open")
        if k == 150:
            bank.inject("C", "stuck")  # found once its command moves away (the 0.5 A step)
        bank.write(cmd)
        bank.advance(1e-3)
        found += [(k, COIL_NAMES[i], kind) for i, kind in chk.update(cmd, bank.read())]
    assert found[0] == (54, "H", "open")
    (k, coil, kind), = found[1:]
    assert (coil, kind) == ("C", "not following") and 200 <= k <= 204
    assert "coil C not following" in chk.describe(COIL_NAMES.index("C"))
