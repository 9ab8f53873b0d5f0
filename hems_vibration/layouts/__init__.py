"""Cabin layout optimisation: rules -> feasible layouts -> coupled harmonic rating -> ranking.

Modules (numpy/scipy only, no rclpy):

- :mod:`~hems_vibration.layouts.cabin`: cabin YAML (points, subjects, rules as data);
- :mod:`~hems_vibration.layouts.enumerate`: every feasible layout from the rules;
- :mod:`~hems_vibration.layouts.cost`: VI = y^T W y, paper Table 6, user matrices;
- :mod:`~hems_vibration.layouts.evaluate`: batched fast path and closed-loop reference;
- :mod:`~hems_vibration.layouts.robustness`: limits, Pareto, phase sampling, sensitivity;
- :mod:`~hems_vibration.layouts.executor`: chunked sweeps (serial, processes, Dask);
- :mod:`~hems_vibration.layouts.study`: a study file -> :class:`StudyResult`;
- :mod:`~hems_vibration.layouts.mission`: missions (conditions with durations) ranked on their exposure;
- :mod:`~hems_vibration.layouts.report`, :mod:`~hems_vibration.layouts.figures`: output.

See docs/layouts.md.
"""

from hems_vibration.layouts.cabin import Cabin, Rule, SubjectSpec, load_cabin
from hems_vibration.layouts.cost import TABLE6, CostMatrix, table6_costs, vibration_index
from hems_vibration.layouts.enumerate import (
    InfeasibleRulesError,
    Layout,
    LayoutSet,
    check_layout,
    count_layouts,
    enumerate_layouts,
)
from hems_vibration.layouts.evaluate import (
    Excitation,
    Plant,
    PlantCompliance,
    SubjectTable,
    closed_loop_aw,
    evaluate_choice,
    plant_compliance,
    subject_tables,
)
from hems_vibration.layouts.study import Ranking, Study, StudyResult, load_study, run_study

__all__ = [
    "Cabin", "Rule", "SubjectSpec", "load_cabin",
    "TABLE6", "CostMatrix", "table6_costs", "vibration_index",
    "InfeasibleRulesError", "Layout", "LayoutSet", "check_layout", "count_layouts", "enumerate_layouts",
    "Excitation", "Plant", "PlantCompliance", "SubjectTable", "closed_loop_aw", "evaluate_choice",
    "plant_compliance", "subject_tables",
    "Ranking", "Study", "StudyResult", "load_study", "run_study",
]
