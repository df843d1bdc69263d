# One consistency check of the live relation T_a_b against its captured expectation (~consistency), published
# on every update of an edge on its chain. d2 = z^T C^-1 z over the 6-D discrepancy z (message convention, frame
# a: [t_live - t_expected; Log(R_live R_expected^T)]) with C = C_live + C_expected; consistent while
# d2 <= threshold = chi2inv(confidence, 6). Units: metres, radians.

string STATUS_OK=OK
# The live relation differs from the captured one by more than the error model allows: a bumped reference, a bent
# tool, a wrong registration. Guarded watches are invalid (INCONSISTENT) while it lasts.
string STATUS_INCONSISTENT=INCONSISTENT
# No relation has been captured yet (~capture_relation): the check is not armed.
string STATUS_NOT_CAPTURED=NOT_CAPTURED
# Otherwise the live relation's lookup status (STALE, MISSING, ...): the check cannot be evaluated now.

# frame_id = frame_a; stamp = the live relation's time.
std_msgs/Header header
string name
string frame_a
string frame_b
# |dt| (m) and |dtheta| (rad) of the discrepancy.
float64 translation_error
float64 rotation_error
float64 d2
float64 threshold
float64 confidence
# The live relation could be evaluated (and a relation was captured).
bool valid
# valid and d2 <= threshold.
bool consistent
string status
string message
