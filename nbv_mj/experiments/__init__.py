"""Experiments: simulated and hardware episodes, runs of many trials into results files, their
report (Table II), comparisons, parameter sweeps, the demo, and the scene protocols.

The public names resolve on first use, so that reading results (``experiments.results``,
``experiments.compare``) loads neither the simulator nor torch.
"""

from __future__ import annotations

from nbv_mj.lazy import lazy_exports

__all__, __getattr__ = lazy_exports(__name__, {
    "Agreement": "compare",
    "compare_trials": "compare",
    "outcome_comparison": "compare",
    "sign_test": "compare",
    "threshold_table": "compare",
    "trial_agreement": "compare",
    "run_demo": "demo",
    "run_episode": "episode",
    "run_hardware_episode": "hardware_episode",
    "DEFAULT_PROTOCOL": "protocol",
    "PROTOCOLS": "protocol",
    "check_protocol": "protocol",
    "policy_config": "protocol",
    "markdown_table": "report",
    "protocol_summary": "report",
    "summarize": "report",
    "write_report": "report",
    "ERROR": "results",
    "TRIAL_FIELDS": "results",
    "ResultsWriter": "results",
    "read_results": "results",
    "RunSpec": "runner",
    "RunTally": "runner",
    "run_trials": "runner",
    "trial_seed": "runner",
    "run_sweep": "sweep",
})
