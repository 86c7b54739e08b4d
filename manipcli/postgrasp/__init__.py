"""The post-grasp statistical framework (Paolini, Rodriguez, Srinivasa & Mason).

Statistics (pure numpy/scipy/scikit-learn): ``kde`` (prior P(x), Botev bandwidth),
``sensing`` (GP likelihood P(z|x) and the posterior grid), ``task_model`` (φ(ε)),
``action`` (P(a_p = 1 | z) by Eq. 6, ``ActionPredictor``), ``calibration``, ``io``
(versioned model files). Simulation side: ``collect`` (trial functions).
"""
