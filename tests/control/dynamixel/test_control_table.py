"""Control tables come from the SDK's own `.model` files, for every model GELLO uses."""

import pytest

from gelloforce.control.dynamixel.control_table import (
    Reg,
    UnknownModelError,
    control_table,
    model_index,
    model_number_by_name,
)

GELLO_MODELS = {1200: "xl330_m288", 1190: "xl330_m077", 1220: "xc330_t288", 1020: "xm430_w350"}


@pytest.mark.parametrize("number,name", GELLO_MODELS.items())
def test_models_have_the_registers_the_driver_uses(number, name):
    table = control_table(number)
    assert table.model_name == name
    assert model_number_by_name(name.upper().replace("_", "-")) == number
    for reg in Reg:
        assert reg.value in table, reg
    # One sync read covers Present Current..Present Position (126..135) on all of them.
    assert table.block(Reg.PRESENT_CURRENT, Reg.PRESENT_POSITION) == (126, 10)
    assert (table[Reg.GOAL_CURRENT].address, table[Reg.GOAL_CURRENT].size) == (102, 2)
    assert (table[Reg.GOAL_POSITION].address, table[Reg.GOAL_POSITION].size) == (116, 4)
    assert table[Reg.BUS_WATCHDOG].address == 98
    assert table[Reg.OPERATING_MODE].eeprom and not table[Reg.TORQUE_ENABLE].eeprom
    assert table.counts_per_rev == 4096


def test_unknown_model_is_a_clear_error():
    assert 1200 in model_index()
    with pytest.raises(UnknownModelError, match="no control table"):
        control_table(4242)
    with pytest.raises(KeyError, match="not in the control table"):
        control_table(1200)["Warp Drive"]
