"""The ground floor of the core: types and helpers every other package (io, sim, engine,
eval, viewer) may import, and which import none of them.

``geometry`` (rotations, quaternions, SE(3)), ``trajectory`` (the timed 6-DoF pose
container), ``pose`` (the one parser of a pose given by a user: text, file or numbers) and
``arrays`` (the numpy array types of annotations).
Errors live beside it in ``paloc.errors``.
"""
