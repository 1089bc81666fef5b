"""Every FMI 2.0 function in every state, on all five native FMUs, against the standard's
co-simulation state table (FMI 2.0.4, section 4.2.4) written out here independently of the C
table: an allowed call answers fmi2OK, any other fmi2Error with a logged message naming the call,
and leaves the instance in the error state. fmpy's own loader makes the calls."""

from __future__ import annotations

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from armcosim.builder.native import NATIVE_MODELS
from armcosim.cosim.fmu_instance import FmuInstance

STATES = ("instantiated", "initializing", "stepping", "terminated", "error")
ALL = set(STATES)
# the standard's table, restricted to the states a synchronous co-simulation FMU has
ALLOWED = {
    "fmi2SetDebugLogging": ALL,
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initializing"},
    "fmi2Terminate": {"stepping"},
    "fmi2Reset": ALL,
    "fmi2GetReal": {"initializing", "stepping", "terminated", "error"},
    "fmi2GetInteger": {"initializing", "stepping", "terminated", "error"},
    "fmi2GetBoolean": {"initializing", "stepping", "terminated", "error"},
    "fmi2GetString": {"initializing", "stepping", "terminated", "error"},
    "fmi2SetReal": {"instantiated", "initializing", "stepping"},
    "fmi2SetInteger": {"instantiated", "initializing", "stepping"},
    "fmi2SetBoolean": {"instantiated", "initializing", "stepping"},
    "fmi2SetString": {"instantiated", "initializing", "stepping"},
    "fmi2GetFMUstate": ALL,
    "fmi2SetFMUstate": ALL,
    "fmi2SerializeFMUstate": ALL,
    "fmi2DeSerializeFMUstate": ALL,
    "fmi2DoStep": {"stepping"},
}


def _restore(slave):
    state = slave.getFMUState()  # allowed in every state
    slave.setFMUState(state)
    slave.freeFMUState(state)


def _roundtrip(slave):
    state = slave.getFMUState()
    slave.serializeFMUState(state)
    slave.freeFMUState(state)


def _deserialise(slave):
    state = slave.getFMUState()
    data = slave.serializeFMUState(state)
    slave.freeFMUState(state)
    slave.freeFMUState(slave.deserializeFMUState(data))


# each call with valid arguments (no variables: only the state decides)
CALLS = {
    "fmi2SetDebugLogging": lambda s: s.setDebugLogging(False, []),
    "fmi2SetupExperiment": lambda s: s.setupExperiment(startTime=0.0, stopTime=1.0),
    "fmi2EnterInitializationMode": lambda s: s.enterInitializationMode(),
    "fmi2ExitInitializationMode": lambda s: s.exitInitializationMode(),
    "fmi2Terminate": lambda s: s.terminate(),
    "fmi2Reset": lambda s: s.reset(),
    "fmi2GetReal": lambda s: s.getReal([]),
    "fmi2GetInteger": lambda s: s.getInteger([]),
    "fmi2GetBoolean": lambda s: s.getBoolean([]),
    "fmi2GetString": lambda s: s.getString([]),
    "fmi2SetReal": lambda s: s.setReal([], []),
    "fmi2SetInteger": lambda s: s.setInteger([], []),
    "fmi2SetBoolean": lambda s: s.setBoolean([], []),
    "fmi2SetString": lambda s: s.setString([], []),
    "fmi2GetFMUstate": lambda s: s.freeFMUState(s.getFMUState()),
    "fmi2SetFMUstate": _restore,
    "fmi2SerializeFMUstate": _roundtrip,
    "fmi2DeSerializeFMUstate": _deserialise,
    "fmi2DoStep": lambda s: s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3),
}
assert set(CALLS) == set(ALLOWED)


class Instance:
    """A native FMU instance through fmpy (armcosim's FmuInstance: its logged messages kept)."""

    def __init__(self, fmu, name: str):
        self.inst = FmuInstance(fmu, name)
        self.slave, self.messages = self.inst.fmu, self.inst.messages

    def drive(self, state: str) -> None:
        """From instantiated to ``state`` by legal calls (the error state: a step of negative size)."""
        s = self.slave
        if state == "instantiated":
            return
        s.setupExperiment(startTime=0.0, stopTime=1.0)
        s.enterInitializationMode()
        if state == "initializing":
            return
        s.exitInitializationMode()
        if state == "terminated":
            s.terminate()
        elif state == "error":
            with pytest.raises(FMICallException):
                s.doStep(currentCommunicationPoint=0.0, communicationStepSize=-1.0)
        self.messages.clear()

    def status(self, call) -> int:
        try:
            call(self.slave)
        except FMICallException as exc:
            return exc.status
        return 0

    def close(self) -> None:
        self.inst.close()


def table_problems(instance, calls: dict, allowed: dict, step: str) -> list[str]:
    """Every function of ``calls`` in every state on fresh instances (``instance(name)``, with
    ``drive``, ``status``, ``messages`` and ``close``), against ``allowed``: an allowed call answers
    OK; any other the error status (3), with a logged message naming it, after which ``step`` is
    refused too. The wrong answers, one line each (FMI 2.0 and FMI 3.0 alike)."""
    wrong = []
    for function, call in calls.items():
        for state in STATES:
            inst = instance(f"{function}-{state}")
            try:
                inst.drive(state)
                status = inst.status(call)
                legal = state in allowed[function]
                errors = [m.text for m in inst.messages if m.status >= 3]
                if legal and status != 0:
                    wrong.append(f"{function} in {state}: status {status}, allowed ({errors})")
                elif not legal:
                    if status != 3:
                        wrong.append(f"{function} in {state}: status {status}, expected the error status (3)")
                    elif not any(function in text for text in errors):
                        wrong.append(f"{function} in {state}: refused without a message naming it ({errors})")
                    elif inst.status(calls[step]) != 3:  # refused: the instance is in the error state
                        wrong.append(f"{function} in {state}: a step after the refusal was accepted")
            finally:
                inst.close()
    return wrong


@pytest.mark.parametrize("model", NATIVE_MODELS)
def test_every_function_in_every_state_follows_the_fmi_2_table(natives, model):
    assert table_problems(lambda name: Instance(natives[model], name), CALLS, ALLOWED, "fmi2DoStep") == []


@pytest.mark.parametrize("model", NATIVE_MODELS)
def test_the_issues_illegal_sequences_answer_fmi2_error(natives, model):
    """GetReal before initialisation, Terminate before it and twice, SetReal after Terminate."""
    md = read_model_description(str(natives[model]))
    output = next(v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real")
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    inst = Instance(natives[model], "a")
    assert inst.status(lambda s: s.getReal([output])) == 3
    assert any("fmi2GetReal called in state instantiated" in m.text for m in inst.messages)
    inst.close()
    inst = Instance(natives[model], "b")
    assert inst.status(lambda s: s.terminate()) == 3
    inst.close()
    inst = Instance(natives[model], "c")
    inst.drive("stepping")
    assert inst.status(lambda s: s.terminate()) == 0
    assert inst.status(lambda s: s.terminate()) == 3
    inst.close()
    inst = Instance(natives[model], "d")
    inst.drive("terminated")
    if inputs:
        assert inst.status(lambda s: s.setReal(inputs[:1], [0.0])) == 3
        assert any("fmi2SetReal called in state terminated" in m.text for m in inst.messages)
    assert inst.status(lambda s: s.getReal([output])) == 0  # values stay readable after the end
    inst.close()


@pytest.mark.parametrize("model", ["ArmPlant", "ArmPlant2Dof"])
def test_a_restored_state_whose_parameters_are_out_of_range_is_refused_not_stepped(natives, model):
    """A state's parameters pass the initialisation's checks: an edited substeps of 2^31 - 1 (found
    by tests/test_sanitizers.py) made one doStep of the plant run for 90 s; now
    fmi2DeSerializeFMUstate refuses it, naming the parameter and its range."""
    import struct

    inst = Instance(natives[model], "plant")
    s = inst.slave
    substeps = next(v.valueReference for v in inst.inst.md.modelVariables if v.name == "substeps")
    s.setInteger([substeps], [7919])  # a value no other word of the state holds
    inst.drive("stepping")
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    state = s.getFMUState()
    data = bytearray(s.serializeFMUState(state))
    s.freeFMUState(state)
    [at] = [i for i in range(0, len(data) - 3, 4) if data[i:i + 4] == struct.pack("<i", 7919)]
    data[at:at + 4] = struct.pack("<i", 2**31 - 1)
    assert inst.status(lambda slave: slave.deserializeFMUState(bytes(data))) == 3  # fmi2Error, at once
    assert any("substeps = 2147483647: must be an integer 1..10000" in m.text for m in inst.messages), inst.messages
    inst.close()


def test_a_restored_controller_state_whose_sample_period_is_out_of_range_is_refused(natives):
    """The controller's sample_period in a state is checked against its range (model.toml's
    [ranges]) by the FMI layer, as at initialisation: an edited 1e-9 s (a million law samples a
    step) is refused at fmi2DeSerializeFMUstate, naming it."""
    import struct

    inst = Instance(natives["ArmController"], "controller")
    s = inst.slave
    period = next(v.valueReference for v in inst.inst.md.modelVariables if v.name == "sample_period")
    s.setReal([period], [2.0**-10])  # a value no other word of the state holds
    inst.drive("stepping")
    state = s.getFMUState()
    data = bytearray(s.serializeFMUState(state))
    found = [i for i in range(0, len(data) - 7, 8) if data[i:i + 8] == struct.pack("<d", 2.0**-10)]
    assert found  # the period, and the law's own copy of its sample time
    for at in found:
        data[at:at + 8] = struct.pack("<d", 1e-9)
    assert inst.status(lambda slave: slave.deserializeFMUState(bytes(data))) == 3  # fmi2Error, at once
    assert any("sample_period = 1e-09: must be within 1e-05..1 s" in m.text for m in inst.messages), inst.messages
    s.freeFMUState(state)
    inst.close()
