"""Small systems that read quantities off a MultibodyPlant's state."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import LeafSystem


class CenterOfMassProbe(LeafSystem):
    """The centre of mass of a formation, the robot position of the report's score.

    SPEC §5: "the robot's position is its centre of mass (the whole system of
    rigid bodies, not one module)". Input ``plant_state`` is the plant's full
    state ``[q; v]``; output ``com_state`` = ``[p_WScm (3); v_WScm (3)]``, the
    position and translational velocity of the formation's centre of mass in
    the world. The output is cached and is only computed when a consumer (the
    metric sink, at its sampling rate) evaluates it.
    """

    def __init__(self, plant: MultibodyPlant, model_instances: list[ModelInstanceIndex]):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("CenterOfMassProbe needs a finalized MultibodyPlant")
        self._plant = plant
        self._instances = list(model_instances)
        self._plant_context = plant.CreateDefaultContext()
        self._state_port = self.DeclareVectorInputPort(
            name="plant_state", size=plant.num_multibody_states())
        self.DeclareVectorOutputPort(
            name="com_state", size=6, calc=self._CalcComState,
            prerequisites_of_calc={self._state_port.ticket()})

    def get_plant_state_input_port(self):
        """The plant's full state ``[q; v]``."""
        return self._state_port

    def get_com_state_output_port(self):
        """``[p_WScm; v_WScm]`` of the formation."""
        return self.get_output_port(0)

    def _CalcComState(self, context, output):
        x = self._state_port.Eval(context)
        if not np.all(np.isfinite(x)):
            # A diverged state: report NaN (the simulation loop stops on it)
            # rather than letting the plant's finiteness check abort.
            output.SetFromVector(np.full(6, np.nan))
            return
        self._plant.SetPositionsAndVelocities(self._plant_context, x)
        p = self._plant.CalcCenterOfMassPositionInWorld(self._plant_context, self._instances)
        v = self._plant.CalcCenterOfMassTranslationalVelocityInWorld(
            self._plant_context, self._instances)
        output.SetFromVector(np.concatenate([p, v]))
