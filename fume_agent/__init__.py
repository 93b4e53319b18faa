"""The FUME agent: listens to a truck's J1939 bus and estimates road grade, vehicle mass and resistance.

Bus input (:mod:`.bus_input`) → J1939 decoding (:mod:`.decoder`) → signal conditioning (:mod:`.tvr`,
:mod:`.signals`) → estimators (:mod:`.estimators`) → outputs (:mod:`.outputs`). The same pipeline
(:mod:`.pipeline`) runs live and over a recording; physics uses frame timestamps only.
"""
