// Test helper of the core tests: a call that must throw InvalidInputError whose message names `field`.
#pragma once

#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "surgnav/core/errors.h"

inline void expectInvalidNaming(const std::function<void()>& f, const std::string& field) {
  try {
    f();
    ADD_FAILURE() << "accepted bad " << field;
  } catch (const surgnav::InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}
