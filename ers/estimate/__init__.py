"""The estimate layer: the fast estimator (DESIGN section 4).

Plan-view ``features``, the compact compiled ``forest``, the bagged-trees ``estimator``,
``placement`` (the recommended base pose) and the estimate JSON ``document``. Imports the
scene and robot layers' numpy models and the exact layer's label document; never
PyBullet or OMPL, so that serving estimates needs neither.
"""
