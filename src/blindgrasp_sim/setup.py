from glob import glob

from setuptools import find_packages, setup

PACKAGE = "blindgrasp_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*_launch.py")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="blindgrasp team",
    maintainer_email="blindgrasp@example.org",
    description="pybullet simulation of the right Allegro Hand V4 holding an object.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "sim = blindgrasp_sim.node:main",
            "can_hand = blindgrasp_sim.can_hand:main",
            "bench = blindgrasp_sim.bench:main",
        ],
    },
)
