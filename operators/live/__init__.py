"""The live relight and what it holds between relights: the handlers and property
updates that relight at once (``relight``), the bake's group kept as a ray scene for the
lights' shadows (``shadows``), a mesh baked at several shapes as the relight blends it
(``shaped``), and the 3D views' shading while the colours are shown (``viewport``).

Above ``data/`` (which it reads and writes through) and below ``export/`` and the
operators: nothing here imports from ``ops/``, ``export/`` or ``viewer/``.
"""
