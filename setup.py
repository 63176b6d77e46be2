"""ament_python package pegimp_ros: impedance campaigns for peg-in-hole on a KUKA LBR."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "pegimp_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["py.typed", "models/*", "models/**/*", "robot/fri/*.pyi",
                                "nodes/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="pegimp maintainers",
    maintainer_email="maintainers@pegimp.dev",
    description="Impedance-parameter campaigns for robotic peg-in-hole assembly on a KUKA LBR.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"trial_scheduler = {PACKAGE}.nodes.trial_scheduler:main",
            f"robot_bridge = {PACKAGE}.nodes.robot_bridge:main",
            f"recorder = {PACKAGE}.nodes.recorder:main",
            f"predictor = {PACKAGE}.nodes.predictor:main",
            f"fri_monitor = {PACKAGE}.nodes.fri_monitor:main",
            f"live_view = {PACKAGE}.nodes.live_view:main",
            f"pegimp = {PACKAGE}.cli.main:main",
        ],
    },
)
