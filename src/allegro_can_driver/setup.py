from glob import glob

from setuptools import find_packages, setup

PACKAGE = "allegro_can_driver"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "README.md"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*_launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="blindgrasp team",
    maintainer_email="blindgrasp@example.org",
    description="Allegro Hand V4 SocketCAN driver, codec and CAN-level emulator.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "driver = allegro_can_driver.node:main",
            "emulator = allegro_can_driver.emulator:main",
            "bench = allegro_can_driver.bench:main",
            "loopback_hub = allegro_can_driver.loopback:main",
        ],
    },
)
