"""setuptools entry for colcon's ament_python build of ``ehm`` (package.xml beside it).

All metadata — name, version, dependencies, the node executables (``[project.scripts]``) — lives in
pyproject.toml, except ``python_requires`` (see the comment there). This file adds what an ament package
installs besides its Python code: the ament index marker
(``share/ament_index/resource_index/packages/ehm``) and ``share/ehm/package.xml``.
setup.cfg puts the executables in ``lib/ehm/`` of the install space, where ROS tools look for them.
"""

from setuptools import setup

#: Python versions the code runs on: 3.11 for everything; 3.12 for the ROS-free core (the ros-jazzy-*
#: wheels, and so the nodes, are cp311 only).
PYTHON_REQUIRES = ">=3.11,<3.13"

setup(
    python_requires=PYTHON_REQUIRES,
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/ehm"]),
        ("share/ehm", ["package.xml"]),
    ],
)
