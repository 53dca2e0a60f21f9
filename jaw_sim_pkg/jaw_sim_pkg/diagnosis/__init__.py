"""
The mismatch finder: fit, locate, explain, report; and synthesis of concealed-effect sets.

Pure numpy/scipy over the physics package; it reads recordings through ``dataset`` (bags of
the rig's format or in-memory trials).
"""
