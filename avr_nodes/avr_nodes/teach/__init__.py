"""Models from recorded views (paper 2.2): ``teach`` records captures (image, reached camera pose, class) into a
bag, ``build_model --from-bag`` turns bags into the object model of a scenario (``captures``: reading them)."""
