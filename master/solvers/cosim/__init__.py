"""The co-simulation on fmpy: the slaves (:mod:`.slave`), the interface contract (:mod:`.contract`),
the coupling schemes with the force predictor (:mod:`.coupling`), their accelerators
(:mod:`.acceleration`) and the master loop (:mod:`.master`).  Importing the package loads none
of them (the monolithic solver takes the contract and the predictor without fmpy)."""
