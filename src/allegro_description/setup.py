from setuptools import find_packages, setup

PACKAGE = "allegro_description"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="blindgrasp team",
    maintainer_email="blindgrasp@example.org",
    description="Right Allegro Hand V4: joint table, geometry, limits, masses.",
    license="Apache-2.0",
    tests_require=["pytest"],
)
