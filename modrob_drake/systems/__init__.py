"""Drake LeafSystems of modrob_drake: one system per algorithm, thin wrappers
(ports, state, events) that call into the pure cores of the package.

Import each system from its own module (e.g.
``from modrob_drake.systems.motion_metrics import MotionMetricSink``).
"""
