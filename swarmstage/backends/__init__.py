"""The backends of the one stack (swarmstage.stack): ``sim`` (the full-loop simulation) and
``lab`` (the lab PC). A backend supplies the camera frames, the robots at the other end of the
radio, and the clock; every node is the stack's."""
