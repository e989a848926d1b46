"""What ``pyproject.toml`` cannot say: ship the top-level ``configs/`` as ``coaxgcs.configs``.

``configs/`` stays where people edit it in a checkout; the wheel carries it inside the package
(read through ``importlib.resources``), and an editable install maps the package onto the
folder. Everything else about the build is in ``pyproject.toml``.
"""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["coaxgcs*", "controller*", "replay*"]), "coaxgcs.configs"],
    package_dir={"coaxgcs.configs": "configs"},
    package_data={"coaxgcs.configs": ["*.toml", "*/*.toml"]},  # every subfolder: cards/, ...
)
