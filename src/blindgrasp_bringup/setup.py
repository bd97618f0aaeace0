from glob import glob

from setuptools import find_packages, setup

PACKAGE = "blindgrasp_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*_launch.py")),
        (f"share/{PACKAGE}/rviz", glob("rviz/*.rviz")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="blindgrasp team",
    maintainer_email="blindgrasp@example.org",
    description="The blindgrasp node graph as data and the launch files built from it.",
    license="Apache-2.0",
    tests_require=["pytest"],
)
