"""Real time on the wall clock (no ROS import): the control periods of the actuation node, their record and
statistics (:mod:`ehm.realtime.periods`), log calls that cost nothing while throttled
(:mod:`ehm.realtime.throttle`), the real-time profile of the 1 kHz chain's processes
(:mod:`ehm.realtime.profile`)."""
