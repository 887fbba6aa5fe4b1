"""The lab bench: the paper's experiments, the demo and the accuracy evaluation.

Modules, each run from the root of a source checkout::

    lab.experiments   the paper's Figure 2 sweeps and the irregular limits (``mocap-clean experiment``)
    lab.demo          the paper's method on a 90° cone (``python -m lab.demo``)
    lab.evaluation    cleanup accuracy, synthetic and on real captures (``python -m lab.evaluation``)

The bench measures the method and the tool; it is not part of the installed tool (the wheel holds
``rigidmap`` and ``mocap_clean`` only), and nothing in those packages imports it.
"""
