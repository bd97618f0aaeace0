from setuptools import find_packages, setup

PACKAGE = "blindgrasp_trials"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "README.md"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="blindgrasp team",
    maintainer_email="blindgrasp@example.org",
    description="Closed-loop trials: run, record (rosbag2 MCAP), judge, plot, suites, report.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            f"trial = {PACKAGE}.cli:trial_main",
            f"suite = {PACKAGE}.cli:suite_main",
            f"report = {PACKAGE}.cli:report_main",
            f"demo = {PACKAGE}.cli:demo_main",
            f"sweep = {PACKAGE}.campaigns.sweep:main",
            f"rehearsal = {PACKAGE}.cli:rehearsal_main",
        ],
    },
)
