model ForceUnicycle
  "Force-controlled unicycle of Han & Wang: x' = v cos(theta), y' = v sin(theta), theta' = omega, v' = u1, omega' = u2"
  input Real u1(unit = "m/s2") "commanded linear acceleration (force per unit mass)";
  input Real u2(unit = "rad/s2") "commanded angular acceleration (torque per unit inertia)";
  output Real x(unit = "m", start = 0) "position x";
  output Real y(unit = "m", start = 0) "position y";
  output Real theta(unit = "rad", start = 0) "heading angle";
  output Real v(unit = "m/s", start = 0) "linear velocity";
  output Real omega(unit = "rad/s", start = 0) "angular velocity";
equation
  der(x) = v * cos(theta);
  der(y) = v * sin(theta);
  der(theta) = omega;
  der(v) = u1;
  der(omega) = u2;
end ForceUnicycle;
