"""The models folder as the package ``mmvs_drake.models`` (see pyproject.toml).

This file only makes ``importlib.resources.files("mmvs_drake.models")`` find the
folder in an editable install as well as in a wheel; the models are loaded by
``package://mmvs_drake_models/<file>`` URLs (see ``mmvs_drake.robot.models``).
"""
