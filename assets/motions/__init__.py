"""Reference motions made offline: the clip format, clip sets, generator, retargeting, checks.

None of this runs while an env steps; the task reads clips through
:class:`quadmimic.envs.motion_library.MotionLibrary`.
"""
