# The python package surgnav (src/surgnav: the client), installed by catkin_python_setup() beside the generated
# messages (surgnav.msg, surgnav.srv). Not for pip: catkin calls it.
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(packages=["surgnav"], package_dir={"": "src"}))
