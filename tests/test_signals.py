"""The signal bank: BITS reads what the devices and the program set, and names a signal that is not there."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from valemu.controller.signals import SignalBank
from valemu.lang import SignalRanges
from valemu.runtime.errors import ValError


def _bank() -> SignalBank:
    return SignalBank(SignalRanges(outputs=(1, 32), inputs=(1001, 1032), soft=(2001, 2512)))


@given(first=st.integers(1001, 1032), count=st.integers(1, 32), value=st.integers(0, 2**32 - 1),
       forced=st.dictionaries(st.integers(1001, 1032), st.booleans(), max_size=4))  # fmt: skip
def test_bits_is_the_binary_number_of_the_states_least_significant_first(first, count, value, forced):
    count = min(count, 1033 - first)
    bank = _bank()
    bank.drive_bits(1001, 32, value)
    for n, on in forced.items():
        bank.force(n if on else -n)
    want = sum(1 << i for i in range(count) if bank.state[first + i])
    assert bank.bits(first, count) == want
    assert bank.bits(first, count) == want  # the second read takes the checked-range path


def test_bits_of_outputs_and_soft_signals():
    bank = _bank()
    for n in (1, 3, 8):
        bank.set_signal(n)
    assert bank.bits(1, 8) == 0b10000101
    bank.set_bits(2001, 4, 0b1010)
    assert bank.bits(2001, 4) == 0b1010


@pytest.mark.parametrize(
    "first, count, message",
    [(1030, 8, "no signal 1033"), (0, 4, "no signal 0"), (1001, 33, "BITS of 33"), (1001, 0, "BITS of 0"),
     (30, 8, "no signal 33")],
)  # fmt: skip
def test_bits_names_the_first_signal_that_is_not_there(first, count, message):
    bank = _bank()
    for _ in range(2):  # a range that failed is checked again, and fails again
        with pytest.raises(ValError) as err:
            bank.bits(first, count)
        assert err.value.message == "*Invalid argument*" and message in err.value.detail
