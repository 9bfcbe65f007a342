"""roverpath: mobility-based path planning and evaluation for planetary exploration rovers.

The science core (``terrain``, ``planning``, ``terramechanics``, ...) is plain Python with no web
or queue imports. It implements the strategy of G. Ishigami, "Mobility-based Path Planning and
Evaluation Strategy for Exploration Rover" (referred to as "the paper" throughout).
"""

from roverpath.compiled_cache import use_versioned_cache

__version__ = "0.1.0"

# before any kernel compiles: a cache directory per version of the compiled code
use_versioned_cache()
