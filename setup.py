from glob import glob

from setuptools import find_packages, setup

package_name = "collocation_planner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/rviz", glob("rviz/*.rviz")),
    ],
    # The nodes' executables are plain launchers, not console scripts: see bin/planner_node.
    scripts=["bin/planner_node", "bin/simulator_node"],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="collocation_planner maintainers",
    maintainer_email="maintainers@collocation-planner.invalid",
    description="Multi-vehicle minimum-time collocation planner with a closed-loop simulator",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "collocation_planner = collocation_planner.cli:main",
        ],
    },
)
