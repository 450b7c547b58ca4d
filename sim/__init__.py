"""Mass-interaction (CORDIS-ANIMA) particle simulation: the dance reference generator.

Nothing here knows about puppets or servos: it produces named particle positions over time.
"""
