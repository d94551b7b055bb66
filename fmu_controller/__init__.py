"""The paper's controllers (Han & Wang): polar coordinates, nominal controller, CLF, CBF,
gamma-m QP and PMN, plus a fixed-rate sampled-data component."""
