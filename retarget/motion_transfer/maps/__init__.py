"""Joint mapping files shipped with the package (TOML; see :mod:`retarget.motion_transfer.mapping` for the format).

``retarget transfer --map NAME`` finds ``NAME.toml`` here when ``NAME`` is not a path.
"""
