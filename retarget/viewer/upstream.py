"""Everything the viewer takes from the rest of ``retarget``, in one place.

``retarget`` is being reorganised into subpackages; when a name moves, only these imports change.
The viewer needs the CasADi model of joint positions and their geometric Jacobian
(:func:`retarget.symbolic.marker_jacobian_function`, the moving-axis formula of the seed that
:mod:`retarget.dls` iterates) and the foot-contact detector (:func:`retarget.contacts.detect_contacts`).
"""

from __future__ import annotations

from retarget.contacts import detect_contacts
from retarget.symbolic import marker_jacobian_function

__all__ = ["detect_contacts", "marker_jacobian_function"]
