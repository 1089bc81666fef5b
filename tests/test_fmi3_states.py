"""Every FMI 3.0 function a co-simulation FMU without event mode answers, in every state, on all
five native FMUs, against the standard's state machine (FMI 3.0.2, section 4.3, restricted to the
states such an FMU has) written out here independently of the C table in fmus/native/fmi3.c: an
allowed call answers fmi3OK, any other fmi3Error with a logged message naming the call, and leaves
the instance in the error state. fmpy's own FMI 3.0 loader makes the calls."""

from __future__ import annotations

import pytest
from fmpy.fmi1 import FMICallException

# the FMU-state round trips call fmpy methods named alike in FMI 2.0 and 3.0: the same helpers
from test_fmi_states import STATES, _deserialise, _restore, _roundtrip, table_problems

from armcosim.fmus import NATIVE_MODELS

ALL = set(STATES)
READ = {"initializing", "stepping", "terminated", "error"}
WRITE = {"instantiated", "initializing", "stepping"}
ALLOWED = {
    "fmi3SetDebugLogging": ALL,
    "fmi3EnterInitializationMode": {"instantiated"},
    "fmi3ExitInitializationMode": {"initializing"},
    "fmi3Terminate": {"stepping"},
    "fmi3Reset": ALL,
    "fmi3GetFloat64": READ, "fmi3GetInt32": READ, "fmi3GetBoolean": READ, "fmi3GetString": READ,
    "fmi3SetFloat64": WRITE, "fmi3SetInt32": WRITE, "fmi3SetBoolean": WRITE, "fmi3SetString": WRITE,
    "fmi3GetFMUState": ALL, "fmi3SetFMUState": ALL, "fmi3SerializeFMUState": ALL, "fmi3DeserializeFMUState": ALL,
    "fmi3DoStep": {"stepping"},
    # hasEventMode = false and no structural parameter: never allowed
    "fmi3EnterEventMode": set(), "fmi3EnterStepMode": set(), "fmi3EnterConfigurationMode": set(),
    "fmi3UpdateDiscreteStates": set(),
}


CALLS = {
    "fmi3SetDebugLogging": lambda s: s.setDebugLogging(False, []),
    "fmi3EnterInitializationMode": lambda s: s.enterInitializationMode(startTime=0.0, stopTime=1.0),
    "fmi3ExitInitializationMode": lambda s: s.exitInitializationMode(),
    "fmi3Terminate": lambda s: s.terminate(),
    "fmi3Reset": lambda s: s.reset(),
    "fmi3GetFloat64": lambda s: s.getFloat64([]),
    "fmi3GetInt32": lambda s: s.getInt32([]),
    "fmi3GetBoolean": lambda s: s.getBoolean([]),
    "fmi3GetString": lambda s: s.getString([]),
    "fmi3SetFloat64": lambda s: s.setFloat64([], []),
    "fmi3SetInt32": lambda s: s.setInt32([], []),
    "fmi3SetBoolean": lambda s: s.setBoolean([], []),
    "fmi3SetString": lambda s: s.setString([], []),
    "fmi3GetFMUState": lambda s: s.freeFMUState(s.getFMUState()),
    "fmi3SetFMUState": _restore,
    "fmi3SerializeFMUState": _roundtrip,
    "fmi3DeserializeFMUState": _deserialise,
    "fmi3DoStep": lambda s: s.doStep(0.0, 1e-3),
    "fmi3EnterEventMode": lambda s: s.enterEventMode(),
    "fmi3EnterStepMode": lambda s: s.enterStepMode(),
    "fmi3EnterConfigurationMode": lambda s: s.enterConfigurationMode(),
    "fmi3UpdateDiscreteStates": lambda s: s.updateDiscreteStates(),
}
assert set(CALLS) == set(ALLOWED)


@pytest.fixture(scope="module")
def fmi3s(natives, fmu_dir):
    from armcosim.builder.native import build_natives

    return {path.stem: path for path in build_natives(fmu_dir, progress=lambda s: None, fmi=3)}


class Instance:
    """An FMI 3.0 instance through fmpy (armcosim's Fmu3Instance: its logged messages kept)."""

    def __init__(self, fmu, name: str):
        from armcosim.cosim.fmu3_instance import Fmu3Instance

        self.inst = Fmu3Instance(fmu, name)
        self.slave, self.messages = self.inst.fmu, self.inst.messages

    def drive(self, state: str) -> None:
        """From instantiated to ``state`` by legal calls (the error state: a step of negative size)."""
        s = self.slave
        if state == "instantiated":
            return
        s.enterInitializationMode(startTime=0.0, stopTime=1.0)
        if state == "initializing":
            return
        s.exitInitializationMode()
        if state == "terminated":
            s.terminate()
        elif state == "error":
            with pytest.raises(FMICallException):
                s.doStep(0.0, -1.0)
        self.messages.clear()

    def status(self, call) -> int:
        try:
            call(self.slave)
        except FMICallException as exc:
            return exc.status
        return 0

    def close(self) -> None:
        self.inst.close()


@pytest.mark.parametrize("model", NATIVE_MODELS)
def test_every_function_in_every_state_follows_the_fmi_3_table(fmi3s, model):
    assert table_problems(lambda name: Instance(fmi3s[model], name), CALLS, ALLOWED, "fmi3DoStep") == []
