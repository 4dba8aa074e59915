"""Request and response bodies (pydantic), the shapes the OpenAPI document shows, one module
per resource; used as ``from paloc_server.schemas import NAME``."""

from paloc_server.schemas.base import ORM, Ident, Request, parse_options
from paloc_server.schemas.evaluations import EvaluationOut, LeaderboardEntry
from paloc_server.schemas.resources import ResourceOut, ShareCreate, ShareOut
from paloc_server.schemas.runs import (
    ArtifactOut,
    AttemptOut,
    Comparison,
    QualityOut,
    QualitySegment,
    RunCreate,
    RunDetail,
    RunOut,
    SimulatorAte,
)
from paloc_server.schemas.submissions import (
    LeaderboardRow,
    SubmissionComparison,
    SubmissionDetail,
    SubmissionFromUploads,
    SubmissionOut,
)
from paloc_server.schemas.suites import (
    Designation,
    SequenceName,
    SuiteCreate,
    SuiteDetail,
    SuiteOut,
    SuiteSequenceIn,
    SuiteSequenceOut,
    SuiteVersionOut,
)
from paloc_server.schemas.uploads import UploadOut
from paloc_server.schemas.users import (
    Login,
    NewToken,
    TokenCreate,
    TokenOut,
    UserCreate,
    UserOut,
    check_new_user,
)

__all__ = [
    "ArtifactOut",
    "AttemptOut",
    "Comparison",
    "Designation",
    "EvaluationOut",
    "Ident",
    "LeaderboardEntry",
    "LeaderboardRow",
    "Login",
    "NewToken",
    "ORM",
    "QualityOut",
    "QualitySegment",
    "Request",
    "ResourceOut",
    "RunCreate",
    "RunDetail",
    "RunOut",
    "SequenceName",
    "ShareCreate",
    "ShareOut",
    "SimulatorAte",
    "SubmissionComparison",
    "SubmissionDetail",
    "SubmissionFromUploads",
    "SubmissionOut",
    "SuiteCreate",
    "SuiteDetail",
    "SuiteOut",
    "SuiteSequenceIn",
    "SuiteSequenceOut",
    "SuiteVersionOut",
    "TokenCreate",
    "TokenOut",
    "UploadOut",
    "UserCreate",
    "UserOut",
    "check_new_user",
    "parse_options",
]
